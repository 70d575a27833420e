// Live check: connect @foxglove/ws-protocol's FoxgloveClient to `swarm launch --foxglove HOST:PORT`,
// subscribe to every advertised channel, decode every message with protobufjs from the advertised
// FileDescriptorSet (JSON for /stats), until the server closes the connection (the viewer ends by
// itself shortly after the run's result) or MAX seconds pass.
//
// foxglove-sdk servers accept only the WebSocket subprotocol "foxglove.sdk.v1", while the npm
// FoxgloveClient offers "foxglove.websocket.v1" (FoxgloveClient.SUPPORTED_SUBPROTOCOL) when it makes
// its own socket; so it is given a `ws` WebSocket that offers "foxglove.sdk.v1".
//
// usage: node live_client.js ws://127.0.0.1:PORT [--max S=120] [--subprotocol P=foxglove.sdk.v1]
//                            [--out DIR=.] [--expect-end]
//   --expect-end: the run must end while connected: the server closes the connection, /events
//   holds the world's "run done" line and no "left ..., before the run ended" warning.
// Writes DIR/live.schemas.json (the advertised schemas) and DIR/live.result.json.
// Exit 0 = PASS, 1 = FAIL.
"use strict";
const fs = require("fs");
const path = require("path");
const WebSocket = require("ws");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");
const { SceneTracker } = require("./scene_checks");

const args = process.argv.slice(2);
const opt = (name, dflt) => { const i = args.indexOf(name); return i >= 0 && i + 1 < args.length ? args[i + 1] : dflt; };
const url = args[0];
if (!url || url.startsWith("--")) {
  console.error("usage: node live_client.js ws://HOST:PORT [--max S] [--subprotocol P] [--out DIR] [--expect-end]");
  process.exit(2);
}
const maxSeconds = Number(opt("--max", 120));
const subprotocol = opt("--subprotocol", "foxglove.sdk.v1");
const outDir = opt("--out", ".");
const expectEnd = args.includes("--expect-end");

const t0 = Date.now();
const since = () => ((Date.now() - t0) / 1000).toFixed(2);
console.log(`FoxgloveClient.SUPPORTED_SUBPROTOCOL = ${JSON.stringify(FoxgloveClient.SUPPORTED_SUBPROTOCOL)}`);
console.log(`client started at epoch ${(t0 / 1000).toFixed(3)}`);
console.log(`connecting to ${url}, offering subprotocol(s) ${JSON.stringify([subprotocol])}`);

const ws = new WebSocket(url, [subprotocol]);
ws.on("upgrade", (res) => console.log(`[${since()} s] HTTP upgrade: ${res.statusCode}, Sec-WebSocket-Protocol: ${res.headers["sec-websocket-protocol"]}`));
ws.on("unexpected-response", (_req, res) => { errors.push(`unexpected HTTP response ${res.statusCode}`); console.log(`unexpected HTTP response: ${res.statusCode} ${res.statusMessage}`); });
const client = new FoxgloveClient({ ws });

const channels = new Map();     // channelId -> channel
const subs = new Map();         // subscriptionId -> channel
const types = new Map();        // channelId -> protobufjs Type (null for JSON)
const perTopic = {}, perSchema = {}, bytesPerTopic = {};
const samples = {};             // "schema topic" -> {first, last}
const decodeErrors = [];
const events = [];
const liveSchemas = {};
const errors = [];
const scene = new SceneTracker({ presence: true });
const statsSteps = [];
let decoded = 0, opened = false, closedByServer = false, closeInfo = null, finished = false;

function typeFor(ch) {
  if (types.has(ch.id)) return types.get(ch.id);
  let t = null;
  if (ch.encoding === "protobuf" && ch.schemaEncoding === "protobuf") {
    const fds = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
    t = protobuf.Root.fromDescriptor(fds).lookupType(ch.schemaName);
  }
  types.set(ch.id, t);
  return t;
}

// protobufjs' Root.fromDescriptor camelCases field names (column_count -> columnCount); use the
// proto's own snake_case names
function snake(o) {
  if (ArrayBuffer.isView(o)) return o;
  if (Array.isArray(o)) return o.map(snake);
  if (o && typeof o === "object") {
    const r = {};
    for (const [k, v] of Object.entries(o)) r[k.replace(/[A-Z]/g, (c) => "_" + c.toLowerCase())] = snake(v);
    return r;
  }
  return o;
}

client.on("open", () => { opened = true; console.log(`[${since()} s] open (epoch ${(Date.now() / 1000).toFixed(3)}); negotiated protocol = ${JSON.stringify(ws.protocol)}`); });
client.on("error", (e) => { errors.push(String((e && e.message) || e)); console.log("client error:", (e && e.message) || e); });
client.on("close", (e) => {
  closeInfo = { code: e.code, reason: String(e.reason || ""), at_s: Number(since()) };
  console.log(`[${since()} s] close: code=${e.code} reason=${JSON.stringify(closeInfo.reason)}`);
  if (!finished) { closedByServer = opened; finish("connection closed"); }
});
client.on("serverInfo", (info) => console.log("serverInfo:", JSON.stringify({ name: info.name, capabilities: info.capabilities, supportedEncodings: info.supportedEncodings, metadata: info.metadata })));
client.on("status", (s) => console.log("status:", JSON.stringify(s)));
client.on("advertise", (chs) => {
  for (const ch of chs) {
    channels.set(ch.id, ch);
    console.log(`[${since()} s] advertise: id=${ch.id} topic=${ch.topic} encoding=${ch.encoding} schemaName=${ch.schemaName} schemaEncoding=${ch.schemaEncoding}`);
    liveSchemas[ch.schemaName] = { encoding: ch.schemaEncoding, base64: ch.schemaEncoding === "protobuf" ? ch.schema : Buffer.from(ch.schema).toString("base64") };
    subs.set(client.subscribe(ch.id), ch);
  }
});
client.on("unadvertise", (ids) => console.log(`[${since()} s] unadvertise: ${JSON.stringify(ids)}`));

client.on("message", ({ subscriptionId, timestamp, data }) => {
  const ch = subs.get(subscriptionId);
  if (!ch) { errors.push(`message for unknown subscription ${subscriptionId}`); return; }
  perTopic[ch.topic] = (perTopic[ch.topic] ?? 0) + 1;
  perSchema[ch.schemaName] = (perSchema[ch.schemaName] ?? 0) + 1;
  bytesPerTopic[ch.topic] = (bytesPerTopic[ch.topic] ?? 0) + data.byteLength;
  const buf = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const where = `${ch.topic}#${perTopic[ch.topic]}`;
  let obj;
  try {
    if (ch.encoding === "json") obj = JSON.parse(Buffer.from(buf).toString("utf8"));
    else {
      const T = typeFor(ch);
      obj = snake(T.toObject(T.decode(buf), { longs: String, enums: String, bytes: Buffer, defaults: true }));
    }
  } catch (e) { decodeErrors.push(`${where}: ${e.message}`); return; }
  decoded++;
  if (ch.schemaName === "foxglove.Log") events.push(`${obj.level} ${obj.name}: ${obj.message}`);
  if (ch.schemaName === "foxglove.SceneUpdate") scene.add(obj, where);
  if (ch.topic === "/stats") statsSteps.push(obj.step);
  const key = `${ch.schemaName} ${ch.topic.replace(/^\/robot\d+\/vbin$/, "/robot*/vbin")}`;
  if (!samples[key]) samples[key] = { first: obj, firstTs: String(timestamp) };
  samples[key].last = obj;
  samples[key].lastTs = String(timestamp);
});

function summarizeGrid(g) {
  return {
    timestamp: g.timestamp, frame_id: g.frame_id, pose: g.pose, column_count: g.column_count,
    cell_size: g.cell_size, row_stride: g.row_stride, cell_stride: g.cell_stride,
    fields: g.fields, data_len: g.data ? g.data.length : 0,
    rows: g.data && g.row_stride ? g.data.length / g.row_stride : null,
  };
}
function summarizeScene(s) {
  const brief = (e) => ({ id: e.id, timestamp: e.timestamp, lifetime: e.lifetime, frame_locked: e.frame_locked,
    spheres: e.spheres.length, lines: e.lines.map((l) => l.points.length + " points"), texts: e.texts.map((t) => t.text),
    cubes: e.cubes.length, metadata: Object.fromEntries(e.metadata.map((kv) => [kv.key, kv.value])) });
  const trail = s.entities.filter((e) => e.id.startsWith("trail/")).pop();
  return { deletions: s.deletions.map((d) => d.id), entity_ids: s.entities.map((e) => e.id),
    first_entity: s.entities.length ? brief(s.entities[0]) : null, a_trail_piece: trail ? brief(trail) : null };
}

function finish(why) {
  if (finished) return;
  finished = true;
  clearTimeout(timer);
  const problems = [];
  console.log(`\n==== summary (${why}, ${since()} s after start) ====`);
  console.log("negotiated protocol:", JSON.stringify(ws.protocol));
  console.log("advertised channels:", channels.size, JSON.stringify([...channels.values()].map((c) => c.topic).sort()));
  console.log("messages per topic:", JSON.stringify(perTopic));
  console.log("bytes per topic:", JSON.stringify(bytesPerTopic));
  console.log("messages per schemaName:", JSON.stringify(perSchema));
  console.log("decoded OK:", decoded, " decode errors:", decodeErrors.length, JSON.stringify(decodeErrors.slice(0, 5)));
  console.log("client errors:", errors.length, JSON.stringify(errors.slice(0, 5)));
  const gaps = [];
  for (let i = 1; i < statsSteps.length; i++) if (statsSteps[i] !== statsSteps[i - 1] + 1) gaps.push(`${statsSteps[i - 1]}->${statsSteps[i]}`);
  console.log(`/stats steps: ${statsSteps.length ? `${statsSteps[0]}..${statsSteps[statsSteps.length - 1]}` : "none"}, gaps: ${gaps.length ? gaps.join(" ") : "none"}`);
  const sr = scene.finish();
  const ss = sr.summary;
  console.log(`/robots: ${ss.updates} SceneUpdates, ${ss.entities} entities, ${ss.deletions} deletions; distinct ids by kind ${JSON.stringify(ss.distinct_ids_by_kind)}, entities by kind ${JSON.stringify(ss.entities_by_kind)}; last robot step ${ss.last_robot_step}`);
  console.log(`/robots ids: ${JSON.stringify(ss.ids)}`);
  console.log(`/robots deleted ids: ${JSON.stringify(ss.deleted_ids)}`);
  console.log(`/robots keyframes (step -> first update holding every trail piece and the targets): ${JSON.stringify(ss.keyframes)}`);
  console.log(`/robots max entities in one update: ${ss.max_entities_per_update}; max trail entities in a non-keyframe update: ${ss.max_trail_entities_per_update_outside_keyframes}`);
  console.log(`/robots steps (before the last) with fewer plan/<i> entities than robots, step:count: ${ss.steps_with_fewer_plans_than_robots.length ? ss.steps_with_fewer_plans_than_robots.join(" ") : "none"}`);
  console.log(`/robots entities without timestamp/lifetime: ${JSON.stringify(ss.absent)}`);
  console.log("all /events (foxglove.Log) received, in order:");
  for (const e of events) console.log("  " + e);
  for (const [key, s] of Object.entries(samples)) {
    const [schema] = key.split(" ");
    const show = (o) => schema === "foxglove.Grid" ? summarizeGrid(o) : schema === "foxglove.SceneUpdate" ? summarizeScene(o) : o;
    console.log(`\n-- sample ${key} (first, ts=${s.firstTs}):\n${JSON.stringify(show(s.first))}`);
    if (s.last !== s.first) console.log(`-- sample ${key} (last, ts=${s.lastTs}):\n${JSON.stringify(show(s.last))}`);
  }

  if (!opened) problems.push("never connected");
  if (ws.protocol !== subprotocol) problems.push(`negotiated protocol ${JSON.stringify(ws.protocol)}, offered ${JSON.stringify(subprotocol)}`);
  for (const s of ["foxglove.Grid", "foxglove.SceneUpdate", "foxglove.Log"]) if (!perSchema[s]) problems.push(`no ${s} message received`);
  for (const t of ["/map", "/coverage", "/bin", "/robots", "/stats", "/events"]) if (!perTopic[t]) problems.push(`no message on ${t}`);
  if (decodeErrors.length) problems.push(`${decodeErrors.length} decode errors, first: ${decodeErrors[0]}`);
  if (errors.length) problems.push(`${errors.length} client errors, first: ${errors[0]}`);
  for (const p of sr.problems) problems.push(`/robots: ${p}`);
  if (expectEnd) {
    if (opened && !closedByServer) problems.push(`the server did not end the connection within ${maxSeconds} s`);
    if (!events.some((e) => /^INFO world: run done: /.test(e))) problems.push('no "INFO world: run done: ..." line on /events');
    const early = events.filter((e) => /^WARNING .* left .*before the run ended/.test(e));
    if (early.length) problems.push(`/events warns of processes leaving before the run ended: ${JSON.stringify(early)}`);
  }
  const pass = problems.length === 0;
  console.log(`\nproblems: ${problems.length}`);
  for (const p of problems) console.log("  " + p);
  console.log(`LIVE CHECK: ${pass ? "PASS" : "FAIL"}`);
  fs.writeFileSync(path.join(outDir, "live.schemas.json"), JSON.stringify(liveSchemas, null, 1));
  fs.writeFileSync(path.join(outDir, "live.result.json"), JSON.stringify({
    url, pass, problems, negotiated: ws.protocol, close: closeInfo, closed_by_server: closedByServer,
    per_topic: perTopic, per_schema: perSchema, bytes_per_topic: bytesPerTopic, decoded, events,
    stats_steps: statsSteps.length ? [statsSteps[0], statsSteps[statsSteps.length - 1]] : null, stats_gaps: gaps, robots: ss }, null, 1));
  try { client.close(); } catch {}
  setTimeout(() => process.exit(pass ? 0 : 1), 200);
}

const timer = setTimeout(() => finish(`${maxSeconds} s passed`), maxSeconds * 1000);
