// Plays a .glb in Node with three.js, as a web viewer would: GLTFLoader, AnimationMixer, the
// first clip. Usage: node play.mjs FILE.glb
// Exits non-zero unless the file has at least one animation, a SkinnedMesh with a Skeleton,
// and bone world transforms that change over the clip; prints how many bones moved and by
// how much, and how far the skinned mesh's vertices moved.
import * as THREE from 'three';
import { loadGltf } from './load.mjs';

// A bone "moved" when its world position changed by more than 0.1 mm or its world
// orientation by more than 0.01 degrees between any sample and the first.
const MOVED_M = 1e-4;
const MOVED_RAD = THREE.MathUtils.degToRad(0.01);
const SAMPLES = 9;

function fail(message) {
  console.error(`play.mjs: ${message}`);
  process.exit(1);
}

const file = process.argv[2];
if (!file || process.argv.length > 3) {
  console.error('usage: node play.mjs FILE.glb');
  process.exit(2);
}

let gltf;
try {
  gltf = await loadGltf(file);
} catch (e) {
  fail(`${file}: GLTFLoader failed: ${e && e.message ? e.message : e}`);
}

if (gltf.animations.length < 1) fail(`${file}: no animation`);
let skinned = null;
gltf.scene.traverse((o) => {
  if (!skinned && o.isSkinnedMesh && o.skeleton) skinned = o;
});
if (!skinned) fail(`${file}: no SkinnedMesh with a Skeleton`);
const bones = skinned.skeleton.bones;
if (bones.length === 0) fail(`${file}: the skeleton has no bones`);

const clip = gltf.animations[0];
const mixer = new THREE.AnimationMixer(gltf.scene);
mixer.clipAction(clip).play();

// Samples bone world transforms and a few skinned vertices at evenly spaced times.
const position = skinned.geometry.getAttribute('position');
const vertexIds = [0, Math.floor(position.count / 2), position.count - 1];
function sample(t) {
  mixer.setTime(t);
  gltf.scene.updateMatrixWorld(true);
  skinned.skeleton.update();
  const out = { bones: [], vertices: [] };
  for (const b of bones) {
    const p = new THREE.Vector3(), q = new THREE.Quaternion(), s = new THREE.Vector3();
    b.matrixWorld.decompose(p, q, s);
    out.bones.push({ p, q });
  }
  for (const i of vertexIds) {
    const v = new THREE.Vector3().fromBufferAttribute(position, i);
    skinned.applyBoneTransform(i, v);
    out.vertices.push(v.applyMatrix4(skinned.matrixWorld));
  }
  return out;
}

const duration = clip.duration;
const samples = [];
for (let k = 0; k < SAMPLES; ++k) samples.push(sample((duration * k) / (SAMPLES - 1)));

let moved = 0, maxShift = 0, maxTurn = 0, maxVertex = 0;
for (let b = 0; b < bones.length; ++b) {
  let shift = 0, turn = 0;
  for (const s of samples.slice(1)) {
    shift = Math.max(shift, s.bones[b].p.distanceTo(samples[0].bones[b].p));
    turn = Math.max(turn, s.bones[b].q.angleTo(samples[0].bones[b].q));
  }
  if (shift > MOVED_M || turn > MOVED_RAD) ++moved;
  maxShift = Math.max(maxShift, shift);
  maxTurn = Math.max(maxTurn, turn);
}
for (let v = 0; v < vertexIds.length; ++v)
  for (const s of samples.slice(1))
    maxVertex = Math.max(maxVertex, s.vertices[v].distanceTo(samples[0].vertices[v]));

console.log(
  `${file}: clip "${clip.name}" ${duration.toFixed(3)} s, ${clip.tracks.length} tracks; ` +
    `SkinnedMesh "${skinned.name}" with ${bones.length} bones, ${position.count} vertices; ` +
    `${moved}/${bones.length} bones moved over ${SAMPLES} samples ` +
    `(max ${(maxShift * 1000).toFixed(1)} mm, max ${THREE.MathUtils.radToDeg(maxTurn).toFixed(1)} deg); ` +
    `skinned vertices moved up to ${(maxVertex * 1000).toFixed(1)} mm`);
if (moved === 0) fail(`${file}: no bone's world transform changed over the clip`);
process.exit(0);
