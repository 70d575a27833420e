// Compare the schemas the live server advertised (live_client.js writes live.schemas.json) with
// those in an export (check_export.js writes VIEW.schemas.json): the same bytes are expected, the
// live view and the export being made by the same scene code.
// usage: node compare_schemas.js LIVE.schemas.json VIEW.schemas.json   (exit 0 = identical)
"use strict";
const fs = require("fs");
if (process.argv.length < 4) { console.error("usage: node compare_schemas.js LIVE.schemas.json VIEW.schemas.json"); process.exit(2); }
const a = JSON.parse(fs.readFileSync(process.argv[2], "utf8")), b = JSON.parse(fs.readFileSync(process.argv[3], "utf8"));
let ok = true;
for (const k of [...new Set([...Object.keys(a), ...Object.keys(b)])].sort()) {
  const same = a[k] && b[k] && a[k].encoding === b[k].encoding && a[k].base64 === b[k].base64;
  if (!same) ok = false;
  const desc = (x) => x ? `${x.encoding} ${Buffer.from(x.base64, "base64").length}B` : "-";
  console.log(`${k}: live ${desc(a[k])}, export ${desc(b[k])} -> ${same ? "identical bytes" : "DIFFERENT"}`);
}
console.log(ok ? "SCHEMAS: identical" : "SCHEMAS: differ");
process.exit(ok ? 0 : 1);
