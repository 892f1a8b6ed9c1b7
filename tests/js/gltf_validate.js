// Validates a glTF/GLB file with the Khronos glTF-Validator; prints a JSON summary of the report.
const validator = require('gltf-validator');
const fs = require('fs');
const path = process.argv[2];
const data = new Uint8Array(fs.readFileSync(path));
validator.validateBytes(data, {uri: path, maxIssues: 50}).then((r) => {
  console.log(JSON.stringify({errors: r.issues.numErrors, warnings: r.issues.numWarnings, infos: r.issues.numInfos,
    messages: r.issues.messages.slice(0, 8).map(m => m.code + ' ' + m.pointer + ' ' + m.message)}));
}).catch(e => { console.error(e); process.exit(1); });
