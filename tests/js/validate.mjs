// Validates glTF / GLB files with the Khronos glTF validator.
// Usage: node validate.mjs FILE...
// Prints one summary line per file, and every error and warning; exits non-zero if any file
// has an error or a warning (infos and hints are allowed), or cannot be read.
import fs from 'node:fs/promises';
import path from 'node:path';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const validator = require('gltf-validator');

const SEVERITY = ['error', 'warning', 'info', 'hint'];

async function validateFile(file) {
  const bytes = new Uint8Array(await fs.readFile(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0, // unlimited
    writeTimestamp: false,
    externalResourceFunction: async (uri) =>
      new Uint8Array(await fs.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
  });
  const issues = report.issues;
  const bad = issues.numErrors + issues.numWarnings;
  for (const m of issues.messages) {
    if (m.severity > 1) continue;
    console.log(`  ${SEVERITY[m.severity]} ${m.code}: ${m.message}${m.pointer ? ` (${m.pointer})` : ''}`);
  }
  const info = report.info || {};
  console.log(
    `${file}: ${bad === 0 ? 'OK' : 'FAILED'} — ${issues.numErrors} errors, ` +
      `${issues.numWarnings} warnings, ${issues.numInfos} infos, ${issues.numHints} hints ` +
      `(validator ${report.validatorVersion}; ${info.animationCount ?? '?'} animations, ` +
      `${info.totalVertexCount ?? '?'} vertices)`);
  if (issues.numInfos + issues.numHints > 0) {
    for (const m of issues.messages) {
      if (m.severity <= 1) continue;
      console.log(`  ${SEVERITY[m.severity]} ${m.code}: ${m.message}${m.pointer ? ` (${m.pointer})` : ''}`);
    }
  }
  return bad === 0;
}

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node validate.mjs FILE...');
  process.exit(2);
}
let ok = true;
for (const file of files) {
  try {
    if (!(await validateFile(file))) ok = false;
  } catch (e) {
    console.log(`${file}: FAILED — ${e && e.message ? e.message : e}`);
    ok = false;
  }
}
process.exit(ok ? 0 : 1);
