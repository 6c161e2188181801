// Renders a .glb's first animation as a contact sheet, the way Muybridge's plates show a
// gait: a grid of successive instants, each a flat-shaded side view of the skinned mesh
// (posed by three.js's GLTFLoader and AnimationMixer, skinned on the CPU), with the ground
// line and the skeleton's bones drawn over it.
//
//   node sheet.mjs FILE.glb OUT.ppm [--frames N] [--columns C] [--cell WxH] [--view auto|x|z]
//                  [--ground-tolerance F]
//
// Writes a binary PPM (convert it with `ffmpeg -i OUT.ppm OUT.png`). The camera looks along
// the horizontal axis perpendicular to the root's travel (or along -Z when the root travels
// less than 5 % of the clip's bounds; --view chooses the axis), framing the whole clip's
// bounds so that the travel shows. Prints one line per instant: the time, how many pixels
// the subject covers and its lowest vertex's height. Exits non-zero when the file does not
// load, has no skinned, animated mesh, the mesh does not move, or it floats above or sinks
// into the ground (below).
import fs from 'node:fs';
import * as THREE from 'three';
import { loadGltf } from './load.mjs';

function fail(message) {
  console.error(`sheet.mjs: ${message}`);
  process.exit(1);
}

const args = process.argv.slice(2);
const positional = [];
const options = { frames: 12, columns: 4, cell: [320, 240], view: 'auto', ground: 0.05 };
for (let i = 0; i < args.length; ++i) {
  if (args[i] === '--frames') options.frames = parseInt(args[++i], 10);
  else if (args[i] === '--columns') options.columns = parseInt(args[++i], 10);
  else if (args[i] === '--view') options.view = args[++i];
  else if (args[i] === '--ground-tolerance') options.ground = parseFloat(args[++i]);
  else if (args[i] === '--cell') options.cell = args[++i].split('x').map((s) => parseInt(s, 10));
  else positional.push(args[i]);
}
if (positional.length !== 2 || !(options.frames > 0) || !(options.columns > 0) ||
    !(options.cell[0] > 16 && options.cell[1] > 16) || !['auto', 'x', 'z'].includes(options.view) ||
    !(options.ground > 0)) {
  console.error('usage: node sheet.mjs FILE.glb OUT.ppm [--frames N] [--columns C] [--cell WxH] ' +
                '[--view auto|x|z] [--ground-tolerance F]');
  process.exit(2);
}
const [file, out] = positional;

// Textured files (the Khronos Fox) need a stand-in for the DOM's image decoding.
globalThis.self = globalThis;
globalThis.createImageBitmap = async () => ({ width: 1, height: 1, close() {} });

let gltf;
try {
  gltf = await loadGltf(file);
} catch (e) {
  fail(`${file}: GLTFLoader failed: ${e && e.message ? e.message : e}`);
}
if (gltf.animations.length < 1) fail(`${file}: no animation`);
const meshes = [];
gltf.scene.traverse((o) => {
  if (o.isSkinnedMesh && o.skeleton) meshes.push(o);
});
if (meshes.length === 0) fail(`${file}: no SkinnedMesh with a Skeleton`);

const clip = gltf.animations[0];
const mixer = new THREE.AnimationMixer(gltf.scene);
// Played once and held at the end, so that the last instant is the clip's last pose (a
// repeating action wraps round to the first at the clip's duration).
const action = mixer.clipAction(clip);
action.setLoop(THREE.LoopOnce, 1);
action.clampWhenFinished = true;
action.play();

// World-space triangles of every skinned mesh, and the bones' world segments, at time t.
function pose(t) {
  mixer.setTime(t);
  gltf.scene.updateMatrixWorld(true);
  const triangles = [];
  const bones = [];
  for (const mesh of meshes) {
    mesh.skeleton.update();
    const position = mesh.geometry.getAttribute('position');
    const world = [];
    for (let i = 0; i < position.count; ++i) {
      const v = new THREE.Vector3().fromBufferAttribute(position, i);
      mesh.applyBoneTransform(i, v);
      world.push(v.applyMatrix4(mesh.matrixWorld));
    }
    const index = mesh.geometry.getIndex();
    const n = index ? index.count : position.count;
    for (let k = 0; k + 2 < n; k += 3) {
      const a = index ? index.getX(k) : k, b = index ? index.getX(k + 1) : k + 1,
            c = index ? index.getX(k + 2) : k + 2;
      triangles.push([world[a], world[b], world[c]]);
    }
    for (const bone of mesh.skeleton.bones) {
      if (!bone.parent || !bone.parent.isBone) continue;
      bones.push([new THREE.Vector3().setFromMatrixPosition(bone.parent.matrixWorld),
                  new THREE.Vector3().setFromMatrixPosition(bone.matrixWorld)]);
    }
  }
  return { triangles, bones };
}

const times = [];
for (let k = 0; k < options.frames; ++k)
  times.push(options.frames === 1 ? 0 : (clip.duration * k) / (options.frames - 1));
const poses = times.map(pose);

// The view: up is +Y; look along the horizontal direction perpendicular to the travel.
const box = new THREE.Box3();
for (const p of poses)
  for (const tri of p.triangles) for (const v of tri) box.expandByPoint(v);
if (box.isEmpty()) fail(`${file}: the mesh has no vertices`);
const first = poses[0].bones.length ? poses[0].bones[0][0] : box.getCenter(new THREE.Vector3());
const last = poses[poses.length - 1].bones.length ? poses[poses.length - 1].bones[0][0] : first;
const travel = new THREE.Vector3(last.x - first.x, 0, last.z - first.z);
// --view x looks along -X (the picture's right is -Z), z along -Z (right is +X).
const right = options.view === 'x' ? new THREE.Vector3(0, 0, -1)
    : options.view === 'z' || travel.length() <= 0.05 * box.getSize(new THREE.Vector3()).length()
    ? new THREE.Vector3(1, 0, 0)
    : travel.normalize();
const up = new THREE.Vector3(0, 1, 0);
const toward = new THREE.Vector3().crossVectors(right, up);  // toward the viewer
const light = new THREE.Vector3().copy(toward).multiplyScalar(0.8).addScaledVector(up, 0.6)
    .normalize();

// Frame the whole clip's projected bounds (with the ground, y = 0) in every cell.
let umin = Infinity, umax = -Infinity, vmin = Math.min(0, box.min.y), vmax = box.max.y;
for (const p of poses)
  for (const tri of p.triangles)
    for (const v of tri) {
      const u = v.dot(right);
      umin = Math.min(umin, u);
      umax = Math.max(umax, u);
    }
const [W, H] = options.cell;
const margin = 0.05;
const scale = Math.min((W * (1 - 2 * margin)) / (umax - umin || 1),
                       (H * (1 - 2 * margin)) / (vmax - vmin || 1));
const u0 = (umin + umax) / 2, v0 = (vmin + vmax) / 2;
const project = (v) => [W / 2 + (v.dot(right) - u0) * scale, H / 2 - (v.y - v0) * scale,
                        v.dot(toward)];

const columns = Math.min(options.columns, options.frames);
const rows = Math.ceil(options.frames / columns);
const SW = columns * W, SH = rows * H;
const rgb = Buffer.alloc(SW * SH * 3);
const depth = new Float32Array(SW * SH).fill(-Infinity);
function put(x, y, r, g, b) {
  const i = (y * SW + x) * 3;
  rgb[i] = r;
  rgb[i + 1] = g;
  rgb[i + 2] = b;
}
function line(ox, oy, a, b, color) {
  const steps = Math.ceil(Math.max(Math.abs(b[0] - a[0]), Math.abs(b[1] - a[1]))) + 1;
  for (let s = 0; s <= steps; ++s) {
    const x = Math.round(a[0] + ((b[0] - a[0]) * s) / steps);
    const y = Math.round(a[1] + ((b[1] - a[1]) * s) / steps);
    if (x >= 0 && y >= 0 && x < W && y < H) put(ox + x, oy + y, ...color);
  }
}

for (let k = 0; k < poses.length; ++k) {
  const ox = (k % columns) * W, oy = Math.floor(k / columns) * H;
  // Muybridge's backdrop: a dark wall, a lighter ground below y = 0.
  const ground = Math.round(H / 2 - (0 - v0) * scale);
  for (let y = 0; y < H; ++y)
    for (let x = 0; x < W; ++x) {
      const g = y >= ground ? 90 : 30;
      put(ox + x, oy + y, g, g, g + 5);
    }
  let covered = 0;
  for (const [a, b, c] of poses[k].triangles) {
    const pa = project(a), pb = project(b), pc = project(c);
    const normal = new THREE.Vector3().subVectors(b, a).cross(new THREE.Vector3().subVectors(c, a));
    if (normal.lengthSq() === 0) continue;
    const shade = 0.25 + 0.75 * Math.abs(normal.normalize().dot(light));
    const area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
    if (area === 0) continue;
    const x0 = Math.max(0, Math.floor(Math.min(pa[0], pb[0], pc[0])));
    const x1 = Math.min(W - 1, Math.ceil(Math.max(pa[0], pb[0], pc[0])));
    const y0 = Math.max(0, Math.floor(Math.min(pa[1], pb[1], pc[1])));
    const y1 = Math.min(H - 1, Math.ceil(Math.max(pa[1], pb[1], pc[1])));
    for (let y = y0; y <= y1; ++y)
      for (let x = x0; x <= x1; ++x) {
        const px = x + 0.5, py = y + 0.5;
        const w0 = ((pb[0] - px) * (pc[1] - py) - (pb[1] - py) * (pc[0] - px)) / area;
        const w1 = ((pc[0] - px) * (pa[1] - py) - (pc[1] - py) * (pa[0] - px)) / area;
        const w2 = 1 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const z = w0 * pa[2] + w1 * pb[2] + w2 * pc[2];
        const i = (oy + y) * SW + ox + x;
        if (z <= depth[i]) continue;
        if (depth[i] === -Infinity) ++covered;
        depth[i] = z;
        const g = Math.round(235 * shade);
        put(ox + x, oy + y, g, Math.round(g * 0.9), Math.round(g * 0.75));
      }
  }
  for (const [a, b] of poses[k].bones) line(ox, oy, project(a), project(b), [220, 40, 40]);
  line(ox, oy, [0, ground], [W - 1, ground], [200, 200, 200]);
  let lowest = Infinity;
  for (const tri of poses[k].triangles) for (const v of tri) lowest = Math.min(lowest, v.y);
  console.log(`t=${times[k].toFixed(3)} s: ${covered} px, lowest vertex ${lowest.toPrecision(4)}`);
  if (covered === 0) fail(`${file}: the mesh covers no pixel at t=${times[k].toFixed(3)} s`);
}

const header = Buffer.from(`P6\n${SW} ${SH}\n255\n`, 'ascii');
const tmp = `${out}.tmp`;
fs.writeFileSync(tmp, Buffer.concat([header, rgb]));
fs.renameSync(tmp, out);

// Checks a viewer would make at a glance (after the sheet is written, to be looked at): the
// subject moves, and it stands on the ground (y = 0) rather than floating above it or
// sinking into it. The lowest vertex over the clip must be within --ground-tolerance (a
// fraction, 0.05 by default) of the subject's height of the ground: a gallop's suspension
// lifts every foot for a while, but some foot touches down in the clip.
const height = box.max.y - box.min.y;
if (options.frames > 1 && poses.every((p) => p.triangles.every((tri, i) =>
    tri.every((v, j) => v.equals(poses[0].triangles[i][j])))))
  fail(`${file}: the mesh does not move over the clip`);
if (Math.abs(box.min.y) > options.ground * height)
  fail(`${file}: the lowest vertex over the clip is ${box.min.y.toPrecision(4)} from the ` +
       `ground, more than ${100 * options.ground} % of the subject's height ` +
       `(${height.toPrecision(4)}): it ${box.min.y > 0 ? 'floats' : 'sinks into the ground'}`);
