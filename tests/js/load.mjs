// Reads a .glb or .gltf with three.js's GLTFLoader, as a web viewer would (shared by
// play.mjs and sheet.mjs). Rejects with the loader's message.
import fs from 'node:fs';
import path from 'node:path';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

export async function loadGltf(file) {
  const bytes = fs.readFileSync(file);
  const arrayBuffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  return new Promise((resolve, reject) =>
    new GLTFLoader().parse(arrayBuffer, path.dirname(path.resolve(file)) + '/', resolve, reject));
}
