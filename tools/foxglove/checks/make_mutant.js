// Negative control for check_export.js.
//
//   node make_mutant.js IN.mcap OUT.mcap
//     copies IN to OUT with @mcap/core's McapWriter, breaking four messages:
//       1. the first /map Grid loses its timestamp          (a required top-level message field)
//       2. the first /coverage Grid gets an unknown field 99 (not in the official proto)
//       3. the first /stats JSON loses "step"                (required by its own jsonschema)
//       4. the first /robots SceneUpdate with an entity: its first entity loses its lifetime
//          (a required nested message field; binswarm sets it)
//   node make_mutant.js --verify OUT.result.json
//     after `node check_export.js OUT.mcap`: exit 0 if the check FAILED with exactly these four
//     problems, 1 otherwise.
"use strict";
const fs = require("fs");

const EXPECTED = [
  ["/map timestamp", /^required field foxglove\.Grid\.timestamp absent .* in 1 occurrence\(s\); first: \/map#1 /],
  ["/coverage field 99", /^\/coverage#1 .*unknown field number 99 /],
  ["/stats step", /^\/stats#1 .*must have required property 'step'/],
  ["/robots lifetime", /^required field foxglove\.SceneUpdate\.entities\[\]\.lifetime absent .* in 1 occurrence\(s\); first: \/robots#\d+ /],
];

function verify(resultFile) {
  const r = JSON.parse(fs.readFileSync(resultFile, "utf8"));
  let ok = !r.pass && r.problems.length === EXPECTED.length;
  for (const [name, re] of EXPECTED) {
    const hit = r.problems.filter((p) => re.test(p));
    console.log(`  expected problem "${name}": ${hit.length === 1 ? "reported" : `MISSING (${hit.length} matches)`}`);
    if (hit.length !== 1) ok = false;
  }
  for (const p of r.problems) if (!EXPECTED.some(([, re]) => re.test(p))) console.log(`  unexpected problem: ${p}`);
  console.log(`NEGATIVE CONTROL: ${ok ? "PASS (the check failed with exactly the 4 injected problems)" : "FAIL"} -- check verdict ${r.pass ? "PASS" : "FAIL"}, ${r.problems.length} problems`);
  process.exit(ok ? 0 : 1);
}

async function mutate(inFile, outFile) {
  const { McapIndexedReader, McapWriter } = require("@mcap/core");
  const { loadDecompressHandlers, protobufFromBinaryDescriptor } = require("@mcap/support");
  const protobuf = require("protobufjs");
  const buf = fs.readFileSync(inFile);
  const readable = { size: async () => BigInt(buf.length), read: async (o, n) => new Uint8Array(buf.buffer, buf.byteOffset + Number(o), Number(n)) };
  const r = await McapIndexedReader.Initialize({ readable, decompressHandlers: await loadDecompressHandlers() });
  const chunks = [];
  let size = 0n;
  const w = new McapWriter({ writable: { position: () => size, write: async (d) => { chunks.push(Buffer.from(d)); size += BigInt(d.byteLength); } } });
  await w.start({ profile: r.header.profile, library: "binswarm foxglove checks: negative control" });
  const sid = new Map(), cid = new Map();
  for (const s of r.schemasById.values()) sid.set(s.id, await w.registerSchema({ name: s.name, encoding: s.encoding, data: s.data }));
  for (const c of r.channelsById.values()) cid.set(c.id, await w.registerChannel({ topic: c.topic, messageEncoding: c.messageEncoding, schemaId: sid.get(c.schemaId), metadata: c.metadata }));
  const typeOf = (name) => protobufFromBinaryDescriptor([...r.schemasById.values()].find((s) => s.name === name).data).lookupType(name);
  const grid = typeOf("foxglove.Grid"), update = typeOf("foxglove.SceneUpdate");
  const done = new Set();
  for await (const m of r.readMessages()) {
    const topic = r.channelsById.get(m.channelId).topic;
    let data = m.data;
    if (!done.has(topic)) {
      if (topic === "/map") {
        const g = grid.decode(data); g.timestamp = null; data = grid.encode(g).finish(); done.add(topic);
      } else if (topic === "/coverage") {
        const extra = protobuf.Writer.create().uint32((99 << 3) | 0).uint32(7).finish();
        data = Buffer.concat([Buffer.from(data), Buffer.from(extra)]); done.add(topic);
      } else if (topic === "/stats") {
        const o = JSON.parse(Buffer.from(data)); delete o.step; data = Buffer.from(JSON.stringify(o)); done.add(topic);
      } else if (topic === "/robots") {
        const u = update.decode(data);
        if (u.entities.length) {
          if (u.entities[0].lifetime == null) throw new Error("the first /robots entity has no lifetime to remove");
          u.entities[0].lifetime = null; data = update.encode(u).finish(); done.add(topic);
        }
      }
    }
    await w.addMessage({ channelId: cid.get(m.channelId), sequence: m.sequence, logTime: m.logTime, publishTime: m.publishTime, data });
  }
  await w.end();
  fs.writeFileSync(outFile, Buffer.concat(chunks));
  console.log(`wrote ${outFile}; mutated the first message of: ${[...done].join(", ")}`);
  if (done.size !== 4) { console.error("could not make all four mutations"); process.exit(1); }
}

if (process.argv[2] === "--verify" && process.argv[3]) verify(process.argv[3]);
else if (process.argv[2] && process.argv[3]) mutate(process.argv[2], process.argv[3]).catch((e) => { console.error("fatal:", e); process.exit(3); });
else { console.error("usage: node make_mutant.js IN.mcap OUT.mcap | node make_mutant.js --verify OUT.result.json"); process.exit(2); }
