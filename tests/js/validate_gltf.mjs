// Validate glTF / GLB files with the Khronos glTF validator (npm gltf-validator).
//
//   node tests/js/validate_gltf.mjs FILE [FILE ...]
//
// Prints one JSON object: {"FILE": report, ...}, where each report is the
// validator's own (issues.numErrors, issues.numWarnings, issues.messages, info).
// External resources (a .bin or image beside a .gltf) are read from the file's
// folder. Exits 0 when every file was validated (whatever it found), 2 on a
// usage error, 1 when the validator itself failed.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const files = process.argv.slice(2);
if (files.length === 0) {
  process.stderr.write("usage: node validate_gltf.mjs FILE [FILE ...]\n");
  process.exit(2);
}

const reports = {};
try {
  for (const file of files) {
    const bytes = new Uint8Array(await readFile(file));
    reports[file] = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 200,
      externalResourceFunction: async (uri) =>
        new Uint8Array(await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
    });
  }
} catch (err) {
  process.stderr.write(`validator failed: ${err && err.message ? err.message : err}\n`);
  process.exit(1);
}
process.stdout.write(JSON.stringify(reports, null, 1) + "\n");
