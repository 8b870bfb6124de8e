// Validates a glTF or GLB file with the Khronos glTF validator (pinned in package.json):
// prints every message, a summary line and the asset info, and exits 1 when the report has
// any error, 2 when the validator is not installed, 64 on bad usage.
// The validator lives outside the clone, in $LINGO_NODE_DIR (default ~/.cache/lingo/node),
// where .ci/run installs it with `npm ci` from this folder's package-lock.json.
import { readFile } from 'node:fs/promises';
import { createRequire } from 'node:module';
import { homedir } from 'node:os';
import { join } from 'node:path';

const file = process.argv[2];
if (!file || process.argv.length > 3) {
  console.error('usage: node validate.mjs FILE.glb');
  process.exit(64);
}
const nodeDir = process.env.LINGO_NODE_DIR || join(homedir(), '.cache', 'lingo', 'node');
let validator;
try {
  validator = createRequire(join(nodeDir, 'package.json'))('gltf-validator');
} catch (e) {
  console.error(`gltf-validator is not installed under ${nodeDir} (.ci/run installs it): ${e.message}`);
  process.exit(2);
}

const bytes = new Uint8Array(await readFile(file));
const report = await validator.validateBytes(bytes, { uri: file, maxIssues: 0 });
const severities = ['error', 'warning', 'info', 'hint'];
for (const m of report.issues.messages) {
  console.log(`${severities[m.severity] ?? m.severity} ${m.code} at ${m.pointer ?? m.offset ?? '-'}: ${m.message}`);
}
const i = report.issues;
console.log(`gltf-validator ${report.validatorVersion}: ${i.numErrors} errors, ${i.numWarnings} warnings, ${i.numInfos} infos, ${i.numHints} hints`);
console.log(`info: ${JSON.stringify(report.info)}`);
process.exit(i.numErrors > 0 ? 1 : 0);
