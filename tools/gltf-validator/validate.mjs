// Validates glTF/GLB files with the Khronos glTF validator and prints one JSON report per file:
// {"file", "errors", "warnings", "infos", "messages": [...]}. Exit code 1 if any file has errors.
// Usage: node tools/gltf-validator/validate.mjs FILE...
import { readFile } from "node:fs/promises";
import validator from "gltf-validator";

let failed = false;
for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, { maxIssues: 100 });
  const { numErrors, numWarnings, numInfos, messages } = report.issues;
  const summary = messages.map((m) => `${m.severity === 0 ? "error" : m.severity === 1 ? "warning" : "info"} ${m.code} ${m.pointer ?? ""}: ${m.message}`);
  console.log(JSON.stringify({ file, errors: numErrors, warnings: numWarnings, infos: numInfos, messages: summary }));
  if (numErrors > 0) failed = true;
}
process.exit(failed ? 1 : 0);
