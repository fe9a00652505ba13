// Validate glTF/GLB files with the Khronos glTF Validator; print one JSON report summary per file.
// Usage: node tests/js/validate_gltf.mjs FILE...   (the package comes from the repo's package.json)
import { readFile } from "node:fs/promises";
import validator from "gltf-validator";

const reports = [];
for (const file of process.argv.slice(2)) {
  const report = await validator.validateBytes(new Uint8Array(await readFile(file)), {
    maxIssues: 50,
  });
  reports.push({
    file,
    errors: report.issues.numErrors,
    warnings: report.issues.numWarnings,
    messages: report.issues.messages.map((m) => `${m.severity} ${m.code} ${m.pointer ?? ""}: ${m.message}`),
    info: report.info,
  });
}
process.stdout.write(JSON.stringify(reports));
