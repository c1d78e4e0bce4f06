// Validate a glTF file with the Khronos glTF Validator (npm package gltf-validator, pinned in package.json).
// Usage: node validate.mjs FILE.glb [--json]
// Prints one summary line {"file", "numErrors", "numWarnings", "numInfos", "numHints"} as JSON, then each
// message (code, severity, pointer, text) on stderr; with --json, the validator's whole report on stdout
// instead. Exits 0 when there are no errors, 1 when there are, 2 when the file cannot be read.
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import validator from 'gltf-validator';

const args = process.argv.slice(2);
const file = args.find((a) => !a.startsWith('--'));
if (!file) {
  console.error('usage: node validate.mjs FILE.glb [--json]');
  process.exit(2);
}
let bytes;
try {
  bytes = new Uint8Array(await readFile(file));
} catch (e) {
  console.error(`validate.mjs: cannot read ${file}: ${e.message}`);
  process.exit(2);
}
const severity = ['error', 'warning', 'info', 'hint'];
const report = await validator.validateBytes(bytes, {
  uri: path.basename(file),
  maxIssues: 1000,
  // A .glb from den is self-contained; an external resource would be an error of its own.
  externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri} not allowed`)),
});
const { numErrors, numWarnings, numInfos, numHints } = report.issues;
if (args.includes('--json')) {
  console.log(JSON.stringify(report, null, 2));
} else {
  console.log(JSON.stringify({ file, numErrors, numWarnings, numInfos, numHints }));
  for (const m of report.issues.messages)
    console.error(`${severity[m.severity] ?? m.severity} ${m.code} ${m.pointer ?? ''}: ${m.message}`);
}
process.exit(numErrors > 0 ? 1 : 0);
