// The Khronos glTF Validator on one .gltf file (its external resources read
// from beside it): prints the report, exits 1 where it has errors.
// Used by tests/suite/export.rs; `npm install --prefix tools/validate` first.
import fs from 'fs';
import path from 'path';
import validator from 'gltf-validator';
const file = process.argv[2];
const dir = path.dirname(file);
const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
  uri: path.basename(file),
  externalResourceFunction: (uri) => new Promise((resolve, reject) => {
    try { resolve(new Uint8Array(fs.readFileSync(path.join(dir, decodeURIComponent(uri))))); } catch (e) { reject(e.toString()); }
  }),
});
console.log(JSON.stringify({issues: report.issues, info: report.info, validatorVersion: report.validatorVersion}, null, 1));
process.exit(report.issues.numErrors > 0 ? 1 : 0);
