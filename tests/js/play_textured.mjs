// play.mjs for files with textures (a retargeted Khronos Fox keeps its own): GLTFLoader in
// Node has no DOM to decode images, so this gives it a stand-in `self` and
// createImageBitmap (a 1x1 bitmap per texture; the textures play no part in the check),
// then runs play.mjs unchanged. Usage: node play_textured.mjs FILE.glb
globalThis.self = globalThis;
globalThis.createImageBitmap = async () => ({ width: 1, height: 1, close() {} });
await import('./play.mjs');
