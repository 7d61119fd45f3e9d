// Validate one glTF/GLB file with the Khronos glTF-Validator and print its
// JSON report on stdout.  npm's gltf-validator has no CLI, so this is it.
//
//   node tests/js/validate.mjs FILE [MAX_ISSUES]
//
// The package is resolved from $DANCEKIT_NODE_MODULES when set, else from
// the node_modules folder beside this script (npm install --prefix tests/js).
import { createRequire } from 'node:module';
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const modules = process.env.DANCEKIT_NODE_MODULES || path.join(here, 'node_modules');
const require = createRequire(path.join(modules, '_resolve_from_here.js'));
const validator = require('gltf-validator');

const file = process.argv[2];
if (!file) {
  console.error('usage: node validate.mjs FILE [MAX_ISSUES]');
  process.exit(2);
}
const full = path.resolve(file);
const bytes = new Uint8Array(await readFile(full));
const report = await validator.validateBytes(bytes, {
  uri: path.basename(full),
  maxIssues: Number(process.argv[3] || 1000),
  externalResourceFunction: async (uri) =>
    new Uint8Array(await readFile(path.resolve(path.dirname(full), decodeURIComponent(uri)))),
});
report.validatorVersion = validator.version();
process.stdout.write(JSON.stringify(report));
