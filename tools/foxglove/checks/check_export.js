// Export check: read a Foxglove MCAP with the official @mcap/core readers (+ @mcap/support
// decompression handlers), list its schemas/channels, and validate every message:
//   * protobuf: decode with the file's own schema (FileDescriptorSet, via @mcap/support's
//     protobufFromBinaryDescriptor, the way Foxglove decodes), decode again with the official
//     foxglove protos generated from @foxglove/schemas (generateProto) and compare the two;
//     walk the wire format to find unknown field numbers / wire-type mismatches vs the official
//     proto; convert to the JSON form and validate with ajv against the official JSON schema of
//     @foxglove/schemas (types/ranges); every field the official JSON schema marks `required`
//     must be present, recursively: a message-typed field (a Time, Duration, Pose, ... --
//     SceneEntity.lifetime too) that is unset on the wire is a FAILURE; scalar and repeated fields
//     cannot be absent in proto3 (an unset one reads as its default), so those that carry the
//     default value are only listed.
//   * /robots (SceneUpdate): entity ids, trail pieces (trail/<robot>/<piece>, 10 steps each) and
//     the keyframes every 50 steps, see scene_checks.js.
//   * descriptor: compare every message/enum type in the file's FileDescriptorSet with the
//     official proto (field names, numbers, types, labels, type names, enum values).
//   * json (/stats): JSON.parse every message and validate with ajv against the channel's own
//     jsonschema from the file.
// usage: node check_export.js FILE.mcap    (writes FILE.schemas.json and FILE.result.json beside it;
//                                          exit 0 = PASS, 1 = FAIL, 3 = could not read the file)
"use strict";
const fs = require("fs");
const util = require("util");
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const { loadDecompressHandlers, protobufFromBinaryDescriptor } = require("@mcap/support");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");
const { foxgloveMessageSchemas, foxgloveEnumSchemas, generateProto } = require("@foxglove/schemas/internal");
const officialJson = require("@foxglove/schemas/jsonschema");
const Ajv = require("ajv");
const { SceneTracker } = require("./scene_checks");

const file = process.argv[2];
if (!file) { console.error("usage: node check_export.js FILE.mcap"); process.exit(2); }

const problems = [];   // everything that makes the check FAIL
const notes = [];      // observations that do not
function problem(s) { if (problems.length < 200) problems.push(s); }

// ---------- the official protos, generated from @foxglove/schemas ----------
function officialRoot() {
  const root = new protobuf.Root();
  for (const schema of Object.values(foxgloveMessageSchemas)) {
    if (schema.protoEquivalent != undefined) continue;   // Time/Duration -> google.protobuf.*
    const enums = Object.values(foxgloveEnumSchemas).filter((e) => e.parentSchemaName === schema.name);
    protobuf.parse(generateProto(schema, enums), root, { keepCase: true });
  }
  for (const f of ["google/protobuf/timestamp.proto", "google/protobuf/duration.proto"]) {
    root.addJSON(protobuf.common.get(f).nested);
  }
  root.resolveAll();
  return root;
}
const OFFICIAL = officialRoot();

// ---------- descriptor comparison ----------
const FD_TYPE = { 1: "double", 2: "float", 3: "int64", 4: "uint64", 5: "int32", 6: "fixed64", 7: "fixed32", 8: "bool",
  9: "string", 10: "group", 11: "message", 12: "bytes", 13: "uint32", 14: "enum", 15: "sfixed32", 16: "sfixed64", 17: "sint32", 18: "sint64" };
const TYPE_ENUM_NAME = { TYPE_DOUBLE: 1, TYPE_FLOAT: 2, TYPE_INT64: 3, TYPE_UINT64: 4, TYPE_INT32: 5, TYPE_FIXED64: 6, TYPE_FIXED32: 7, TYPE_BOOL: 8,
  TYPE_STRING: 9, TYPE_GROUP: 10, TYPE_MESSAGE: 11, TYPE_BYTES: 12, TYPE_UINT32: 13, TYPE_ENUM: 14, TYPE_SFIXED32: 15, TYPE_SFIXED64: 16, TYPE_SINT32: 17, TYPE_SINT64: 18 };
function num(v, table) { return typeof v === "string" ? table[v] : v; }

// flatten a FileDescriptorSet (raw descriptor objects, original field names) into fullName -> {kind, desc}
function flattenFds(fdsObj) {
  const out = new Map();
  const files = [];
  for (const f of fdsObj.file ?? []) {
    files.push({ name: f.name, package: f.package, syntax: f.syntax, dependency: f.dependency ?? [] });
    const pkg = f.package ? "." + f.package : "";
    const addMsg = (m, prefix) => {
      const full = `${prefix}.${m.name}`;
      out.set(full, { kind: "message", desc: m, file: f.name });
      for (const n of m.nestedType ?? []) addMsg(n, full);
      for (const e of m.enumType ?? []) out.set(`${full}.${e.name}`, { kind: "enum", desc: e, file: f.name });
    };
    for (const m of f.messageType ?? []) addMsg(m, pkg);
    for (const e of f.enumType ?? []) out.set(`${pkg}.${e.name}`, { kind: "enum", desc: e, file: f.name });
  }
  return { types: out, files };
}

function officialFieldType(field) {
  // protobufjs field -> [typeName (FD_TYPE vocabulary), resolved full name or null]
  if (field.resolvedType instanceof protobuf.Type) return ["message", field.resolvedType.fullName];
  if (field.resolvedType instanceof protobuf.Enum) return ["enum", field.resolvedType.fullName];
  return [field.type, null];
}

function compareDescriptor(schemaName, fdsObj) {
  const { types, files } = flattenFds(fdsObj);
  const diffs = [];
  const seen = new Set();
  const visit = (full) => {
    if (seen.has(full)) return;
    seen.add(full);
    const mine = types.get(full);
    const off = OFFICIAL.lookup(full.replace(/^\./, ""));
    if (!mine) { diffs.push(`${full}: referenced but not defined in the file's descriptor`); return; }
    if (!off) { diffs.push(`${full}: not an official type`); return; }
    if (mine.kind === "enum") {
      if (!(off instanceof protobuf.Enum)) { diffs.push(`${full}: enum in file, not in official`); return; }
      const mv = Object.fromEntries((mine.desc.value ?? []).map((v) => [v.name, v.number ?? 0]));
      for (const [k, v] of Object.entries(off.values)) if (mv[k] !== v) diffs.push(`${full}.${k}: official ${v}, file ${mv[k]}`);
      for (const k of Object.keys(mv)) if (!(k in off.values)) diffs.push(`${full}.${k}: extra enum value in file`);
      return;
    }
    if (!(off instanceof protobuf.Type)) { diffs.push(`${full}: message in file, not in official`); return; }
    const mf = new Map((mine.desc.field ?? []).map((f) => [f.name, f]));
    for (const of of off.fieldsArray) {
      const f = mf.get(of.name);
      if (!f) { diffs.push(`${full}.${of.name}: official field missing from file`); continue; }
      const [ot, oref] = officialFieldType(of);
      const ft = FD_TYPE[num(f.type, TYPE_ENUM_NAME)];
      const repeated = num(f.label, { LABEL_OPTIONAL: 1, LABEL_REQUIRED: 2, LABEL_REPEATED: 3 }) === 3;
      if ((f.number ?? 0) !== of.id) diffs.push(`${full}.${of.name}: number official ${of.id}, file ${f.number}`);
      if (ft !== ot) diffs.push(`${full}.${of.name}: type official ${ot}, file ${ft}`);
      if (repeated !== of.repeated) diffs.push(`${full}.${of.name}: repeated official ${of.repeated}, file ${repeated}`);
      if (oref) {
        if (f.typeName !== oref) diffs.push(`${full}.${of.name}: type name official ${oref}, file ${f.typeName}`);
        visit(oref);
      }
    }
    for (const name of mf.keys()) if (!off.fields[name]) diffs.push(`${full}.${name}: extra field in file (not official)`);
  };
  visit("." + schemaName);
  return { diffs, checkedTypes: [...seen], files, definedTypes: types.size };
}

// ---------- wire walker: unknown fields / wire types vs a protobufjs Type ----------
const WIRE = { double: 1, float: 5, int32: 0, int64: 0, uint32: 0, uint64: 0, sint32: 0, sint64: 0, fixed32: 5, fixed64: 1,
  sfixed32: 5, sfixed64: 1, bool: 0, string: 2, bytes: 2 };
function walk(type, buf, path, out) {
  const r = protobuf.Reader.create(buf);
  while (r.pos < r.len) {
    const tag = r.uint32();
    const no = tag >>> 3, wt = tag & 7;
    const f = type.fieldsById[no];
    let sub = null;
    if (wt === 2) { sub = r.bytes(); } else r.skipType(wt);
    if (!f) { out.push(`${path}: unknown field number ${no} (wire type ${wt}) in ${type.fullName}`); continue; }
    let want = f.resolvedType instanceof protobuf.Type ? 2 : f.resolvedType instanceof protobuf.Enum ? 0 : WIRE[f.type];
    const ok = wt === want || (f.repeated && wt === 2 && want !== 2);   // packed repeated scalars
    if (!ok) out.push(`${path}.${f.name}: wire type ${wt}, expected ${want} (${f.type})`);
    if (wt === 2 && f.resolvedType instanceof protobuf.Type) walk(f.resolvedType, sub, `${path}.${f.name}`, out);
  }
}

// ---------- JSON form for the official JSON schema ----------
function toJsonForm(obj) {
  if (Array.isArray(obj)) return obj.map(toJsonForm);
  if (obj && typeof obj === "object") {
    const keys = Object.keys(obj);
    if (keys.length === 2 && "seconds" in obj && "nanos" in obj) return { sec: Number(obj.seconds), nsec: obj.nanos };
    const r = {};
    for (const k of keys) r[k] = toJsonForm(obj[k]);
    return r;
  }
  return obj;
}

// message-typed fields unset on the wire (protobufjs toObject gives null): record the path and
// fill in the type's default (what a proto3 reader sees), so the JSON schema checks the rest
function fillAbsent(type, obj, path, out) {
  for (const f of type.fieldsArray) {
    if (!(f.resolvedType instanceof protobuf.Type)) continue;
    const p = `${path}.${f.name}`;
    if (f.repeated) { (obj[f.name] ?? []).forEach((o) => fillAbsent(f.resolvedType, o, `${p}[]`, out)); continue; }
    if (obj[f.name] == null) {
      out[p] = (out[p] ?? 0) + 1;
      obj[f.name] = f.resolvedType.toObject(f.resolvedType.create({}), { longs: Number, enums: Number, bytes: String, defaults: true, arrays: true });
      fillAbsent(f.resolvedType, obj[f.name], p, {});
    } else fillAbsent(f.resolvedType, obj[f.name], p, out);
  }
}

// required scalar fields (per official JSON schema, recursively) that hold the proto3 default
function defaultRequired(schema, obj, path, out) {
  if (!schema || obj == null) return;
  if (schema.type === "array" && Array.isArray(obj)) { obj.forEach((o, i) => defaultRequired(schema.items, o, `${path}[]`, out)); return; }
  if (schema.type !== "object" || typeof obj !== "object") return;
  for (const k of schema.required ?? []) {
    const v = obj[k];
    const p = `${path}.${k}`;
    const isDefault = v === 0 || v === "" || v === false || (Array.isArray(v) && v.length === 0) || v == null;
    if (isDefault) out[p] = (out[p] ?? 0) + 1;
  }
  for (const [k, s] of Object.entries(schema.properties ?? {})) defaultRequired(s, obj[k], `${path}.${k}`, out);
}

// required fields (per official JSON schema, recursively) that are absent: null in protobufjs'
// toObject(defaults: true) form, which only message-typed fields can be
function absentRequired(schema, obj, path, out, where) {
  if (!schema || obj == null) return;
  if (schema.type === "array") {
    if (Array.isArray(obj)) obj.forEach((o) => absentRequired(schema.items, o, `${path}[]`, out, where));
    return;
  }
  if (schema.type !== "object" || typeof obj !== "object") return;
  for (const k of schema.required ?? []) {
    if (obj[k] == null) {
      const p = `${path}.${k}`;
      if (!out[p]) out[p] = { count: 0, first: where };
      out[p].count++;
    }
  }
  for (const [k, s] of Object.entries(schema.properties ?? {})) absentRequired(s, obj[k], `${path}.${k}`, out, where);
}

function fileReadable(path) {
  const fd = fs.openSync(path, "r");
  const size = fs.fstatSync(fd).size;
  return {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const b = Buffer.alloc(Number(length));
      fs.readSync(fd, b, 0, Number(length), Number(offset));
      return new Uint8Array(b.buffer, b.byteOffset, b.byteLength);
    },
  };
}

function deepEqual(a, b) { return util.isDeepStrictEqual(a, b); }

(async () => {
  const decompressHandlers = await loadDecompressHandlers();
  const reader = await McapIndexedReader.Initialize({ readable: fileReadable(file), decompressHandlers });
  console.log(`file: ${file} (${fs.statSync(file).size} bytes)`);
  console.log(`header: profile=${JSON.stringify(reader.header.profile)} library=${JSON.stringify(reader.header.library)}`);
  const st = reader.statistics;
  if (st) console.log(`statistics: messages=${st.messageCount} schemas=${st.schemaCount} channels=${st.channelCount} chunks=${st.chunkCount} attachments=${st.attachmentCount} metadata=${st.metadataCount} start=${st.messageStartTime} end=${st.messageEndTime}`);
  const compr = {};
  for (const ci of reader.chunkIndexes) compr[ci.compression || "(none)"] = (compr[ci.compression || "(none)"] ?? 0) + 1;
  console.log(`chunk compression: ${JSON.stringify(compr)}`);
  for (const m of reader.metadataIndexes) console.log(`metadata record: ${m.name}`);

  console.log("\nschemas:");
  for (const s of reader.schemasById.values()) console.log(`  id=${s.id} name=${s.name} encoding=${s.encoding} data=${s.data.byteLength} bytes`);
  console.log("channels:");
  for (const c of reader.channelsById.values()) {
    const s = reader.schemasById.get(c.schemaId);
    console.log(`  id=${c.id} topic=${c.topic} messageEncoding=${c.messageEncoding} schema=${s ? s.name : "(none)"} metadata=${JSON.stringify(Object.fromEntries(c.metadata))}`);
  }

  // per-schema machinery
  const ajvOfficial = new Ajv({ strict: false, allErrors: true });
  const ajvOwn = new Ajv({ strict: false, allErrors: true });
  const perSchema = new Map();
  console.log("\ndescriptor vs official proto:");
  for (const s of reader.schemasById.values()) {
    const entry = { schema: s };
    if (s.encoding === "protobuf") {
      entry.fileRoot = protobufFromBinaryDescriptor(s.data);           // @mcap/support (protobufjs 7)
      entry.fileType = entry.fileRoot.lookupType(s.name);
      entry.officialType = OFFICIAL.lookupType(s.name);
      const fdsObj = descriptor.FileDescriptorSet.toObject(descriptor.FileDescriptorSet.decode(s.data), { enums: Number });
      const cmp = compareDescriptor(s.name, fdsObj);
      console.log(`  ${s.name}: ${cmp.files.length} files in set (${cmp.files.map((f) => f.name).join(", ")}), ${cmp.checkedTypes.length} types reachable and compared -> ${cmp.diffs.length ? cmp.diffs.length + " DIFFERENCES" : "identical field names/numbers/types/labels"}`);
      for (const d of cmp.diffs) { console.log(`    DIFF ${d}`); problem(`${s.name} descriptor: ${d}`); }
      const shortName = s.name.replace(/^foxglove\./, "");
      const js = officialJson[shortName];
      if (!js) problem(`${s.name}: no official JSON schema in @foxglove/schemas`);
      else entry.validate = ajvOfficial.compile(js);
    } else if (s.encoding === "jsonschema") {
      entry.ownSchema = JSON.parse(Buffer.from(s.data).toString("utf8"));
      entry.validate = ajvOwn.compile(entry.ownSchema);
      console.log(`  ${s.name}: jsonschema (own), required=${JSON.stringify(entry.ownSchema.required)}`);
    } else {
      problem(`schema ${s.name}: unexpected encoding ${s.encoding}`);
    }
    perSchema.set(s.id, entry);
  }

  // every message
  const perTopic = {}, perSchemaName = {}, defaults = {}, samples = {}, absent = {}, absentReq = {};
  const scene = new SceneTracker({ presence: false });   // presence: absentRequired checks every field
  const levels = {};
  const logs = [];
  let total = 0, lastLog = -1n, outOfOrder = 0;
  for await (const msg of reader.readMessages()) {
    total++;
    const ch = reader.channelsById.get(msg.channelId);
    const e = perSchema.get(ch.schemaId);
    const sname = e ? e.schema.name : "(none)";
    perTopic[ch.topic] = (perTopic[ch.topic] ?? 0) + 1;
    perSchemaName[sname] = (perSchemaName[sname] ?? 0) + 1;
    if (msg.logTime < lastLog) outOfOrder++;
    lastLog = msg.logTime;
    const where = `${ch.topic}#${perTopic[ch.topic]} (logTime ${msg.logTime})`;
    if (!e) { problem(`${where}: channel without schema`); continue; }
    if (e.schema.encoding === "protobuf") {
      if (ch.messageEncoding !== "protobuf") problem(`${where}: messageEncoding ${ch.messageEncoding} with a protobuf schema`);
      let fileObj, offObj;
      try {
        fileObj = e.fileType.toObject(e.fileType.decode(msg.data), { longs: String, enums: String, bytes: String, defaults: true });
      } catch (err) { problem(`${where}: decode with file schema failed: ${err.message}`); continue; }
      try {
        const m = e.officialType.decode(msg.data);
        offObj = e.officialType.toObject(m, { longs: String, enums: String, bytes: String, defaults: true });
        const unk = [];
        walk(e.officialType, msg.data, sname, unk);
        for (const u of unk) problem(`${where}: ${u}`);
        // same bytes when re-encoded with the official type? (field order / canonical form; a note only)
        const re = e.officialType.encode(m).finish();
        if (re.length !== msg.data.length) e.reencodeDiff = (e.reencodeDiff ?? 0) + 1;
      } catch (err) { problem(`${where}: decode with official schema failed: ${err.message}`); continue; }
      // file-schema decode (camelCased by fromDescriptor) vs official decode (keepCase): compare by value
      const snake = (o) => Array.isArray(o) ? o.map(snake) : (o && typeof o === "object") ? Object.fromEntries(Object.entries(o).map(([k, v]) => [k.replace(/[A-Z]/g, (c) => "_" + c.toLowerCase()), snake(v)])) : o;
      if (!deepEqual(snake(fileObj), offObj)) problem(`${where}: decoding with the file's schema and with the official schema differ`);
      // official JSON schema (enums as numbers, bytes base64, times {sec,nsec})
      const jm = e.officialType.toObject(e.officialType.decode(msg.data), { longs: Number, enums: Number, bytes: String, defaults: true, arrays: true });
      // presence of every required field, recursively (null = a message field unset on the wire)
      absentRequired(officialJson[sname.replace(/^foxglove\./, "")], toJsonForm(jm), sname, absentReq, where);
      const ab = {};
      fillAbsent(e.officialType, jm, sname, ab);
      for (const [k, v] of Object.entries(ab)) absent[k] = (absent[k] ?? 0) + v;
      const jform = toJsonForm(jm);
      if (!e.validate(jform)) {
        for (const er of e.validate.errors.slice(0, 5)) problem(`${where}: official JSON schema: ${er.instancePath || "/"} ${er.message} ${JSON.stringify(er.params)}`);
      }
      const d = {};
      defaultRequired(officialJson[sname.replace(/^foxglove\./, "")], jform, sname, d);
      for (const [k, v] of Object.entries(d)) { defaults[k] = (defaults[k] ?? 0) + v; }
      if (sname === "foxglove.Grid") {
        const data = Buffer.from(jm.data, "base64");
        if (jm.row_stride !== jm.column_count * jm.cell_stride) problem(`${where}: row_stride ${jm.row_stride} != column_count*cell_stride`);
        if (data.length % jm.row_stride !== 0) problem(`${where}: data length ${data.length} not a multiple of row_stride`);
        for (const f of jm.fields) if (f.offset >= jm.cell_stride) problem(`${where}: field ${f.name} offset ${f.offset} >= cell_stride`);
      }
      if (sname === "foxglove.Log") { levels[offObj.level] = (levels[offObj.level] ?? 0) + 1; logs.push(`${offObj.level} ${offObj.name}: ${offObj.message}`); }
      const key = `${sname} ${ch.topic.replace(/^\/robot\d+\/vbin$/, "/robot*/vbin")}`;
      if (!samples[key]) samples[key] = offObj;
      else if (sname === "foxglove.SceneUpdate") samples[key + " (last)"] = offObj;
      if (sname === "foxglove.SceneUpdate") {
        const before = scene.keyframes.size;
        scene.add(offObj, where);
        if (scene.keyframes.size > before && !Object.keys(samples).some((k) => k.includes("(first keyframe"))) {
          samples[`${key} (first keyframe, step ${[...scene.keyframes.keys()].pop()})`] = offObj;
        }
      }
    } else {
      if (ch.messageEncoding !== "json") problem(`${where}: messageEncoding ${ch.messageEncoding} with a jsonschema schema`);
      let obj;
      try { obj = JSON.parse(Buffer.from(msg.data).toString("utf8")); }
      catch (err) { problem(`${where}: JSON parse failed: ${err.message}`); continue; }
      if (!e.validate(obj)) for (const er of e.validate.errors.slice(0, 5)) problem(`${where}: own jsonschema: ${er.instancePath || "/"} ${er.message}`);
      const known = Object.keys(e.ownSchema.properties ?? {});
      for (const k of Object.keys(obj)) if (!known.includes(k)) problem(`${where}: property ${k} not in its jsonschema`);
      const key = `${sname} ${ch.topic}`;
      if (!samples[key]) samples[key] = obj;
      samples[key + " (last)"] = obj;
    }
  }

  // stream reader cross-check (reads the whole file sequentially, also checks CRCs)
  const sr = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  sr.append(new Uint8Array(fs.readFileSync(file)));
  let srMessages = 0, srRecords = 0, srFooter = false;
  for (let rec; (rec = sr.nextRecord()); ) { srRecords++; if (rec.type === "Message") srMessages++; if (rec.type === "Footer") srFooter = true; }
  console.log(`\nMcapStreamReader: ${srRecords} records, ${srMessages} messages, footer=${srFooter}, done=${sr.done()}`);
  if (srMessages !== total) problem(`stream reader saw ${srMessages} messages, indexed reader ${total}`);
  if (st && Number(st.messageCount) !== total) problem(`statistics say ${st.messageCount} messages, read ${total}`);
  if (outOfOrder) problem(`${outOfOrder} messages out of log-time order in readMessages()`);
  for (const [p, { count, first }] of Object.entries(absentReq).sort()) {
    problem(`required field ${p} absent (unset message field) in ${count} occurrence(s); first: ${first}`);
  }
  const sceneResult = scene.finish();
  for (const p of sceneResult.problems) problem(`/robots: ${p}`);

  console.log(`\nmessages read (indexed reader): ${total}`);
  console.log("per topic:", JSON.stringify(perTopic));
  console.log("per schema:", JSON.stringify(perSchemaName));
  console.log("Log levels:", JSON.stringify(levels));
  console.log("all /events:", JSON.stringify(logs, null, 1));
  for (const e of perSchema.values()) if (e.reencodeDiff) notes.push(`${e.schema.name}: ${e.reencodeDiff} messages re-encode to a different length with protobufjs (not an error by itself)`);
  const ss = sceneResult.summary;
  console.log(`\n/robots: ${ss.updates} SceneUpdates, ${ss.entities} entities, ${ss.deletions} deletions; distinct ids by kind ${JSON.stringify(ss.distinct_ids_by_kind)}, entities by kind ${JSON.stringify(ss.entities_by_kind)}; last robot step ${ss.last_robot_step}`);
  console.log(`/robots ids: ${JSON.stringify(ss.ids)}`);
  console.log(`/robots deleted ids: ${JSON.stringify(ss.deleted_ids)}`);
  console.log(`/robots keyframes (step -> first update holding every trail piece and the targets): ${JSON.stringify(ss.keyframes)}`);
  console.log(`/robots max entities in one update: ${ss.max_entities_per_update}; max trail entities in a non-keyframe update: ${ss.max_trail_entities_per_update_outside_keyframes}`);
  console.log(`/robots steps (before the last) with fewer plan/<i> entities than robots, step:count: ${ss.steps_with_fewer_plans_than_robots.length ? ss.steps_with_fewer_plans_than_robots.join(" ") : "none"}`);
  console.log("\nrequired fields (official JSON schema) ABSENT on the wire (each is a problem):");
  for (const [p, { count, first }] of Object.entries(absentReq).sort()) console.log(`  ${p}: ${count} occurrences (first ${first})`);
  if (!Object.keys(absentReq).length) console.log("  none");
  console.log("\nmessage-typed fields ABSENT on the wire, required or not (unset submessage; a proto3 reader sees the type's default; filled with it before the JSON-schema check):");
  for (const [k, v] of Object.entries(absent).sort()) console.log(`  ${k}: ${v} occurrences`);
  if (!Object.keys(absent).length) console.log("  none");
  console.log("\nrequired fields (official JSON schema) that carry the proto3 default value (present-but-default is indistinguishable from absent in proto3):");
  for (const [k, v] of Object.entries(defaults).sort()) console.log(`  ${k}: ${v} messages`);
  console.log("\nsamples:");
  for (const [k, o] of Object.entries(samples)) {
    let show = o;
    if (k.startsWith("foxglove.Grid")) show = { ...o, data: `<${Buffer.from(o.data, "base64").length} bytes>` };
    if (k.startsWith("foxglove.SceneUpdate")) {
      const brief = (en) => ({ id: en.id, frame_id: en.frame_id, timestamp: en.timestamp, lifetime: en.lifetime, frame_locked: en.frame_locked, spheres: en.spheres.length, lines: en.lines.map((l) => ({ type: l.type, points: l.points.length, thickness: l.thickness, scale_invariant: l.scale_invariant })), texts: en.texts.map((t) => t.text), cubes: en.cubes.length, metadata: Object.fromEntries(en.metadata.map((kv) => [kv.key, kv.value])) });
      const trail = o.entities.filter((en) => en.id.startsWith("trail/")).pop();
      show = { deletions: o.deletions.map((d) => d.id), entity_ids: o.entities.map((en) => en.id),
        first_entity: o.entities.length ? brief(o.entities[0]) : null, a_trail_piece: trail ? brief(trail) : null };
    }
    const text = JSON.stringify(show);
    console.log(`-- ${k}:\n${k.startsWith("foxglove.SceneUpdate") ? text : text.slice(0, 1500)}`);
  }
  const schemaDump = {};
  for (const sc of reader.schemasById.values()) schemaDump[sc.name] = { encoding: sc.encoding, base64: Buffer.from(sc.data).toString("base64") };
  fs.writeFileSync(file.replace(/\.mcap$/, "") + ".schemas.json", JSON.stringify(schemaDump, null, 1));
  fs.writeFileSync(file.replace(/\.mcap$/, "") + ".result.json", JSON.stringify({
    file, pass: problems.length === 0, problems, notes, messages: total, per_topic: perTopic, per_schema: perSchemaName,
    events: logs, robots: ss, absent_required: absentReq, defaults }, null, 1));
  console.log("\nnotes:", notes.length ? notes : "none");
  console.log(`problems: ${problems.length}`);
  for (const p of problems.slice(0, 60)) console.log("  " + p);
  console.log(`\nEXPORT CHECK: ${problems.length === 0 ? "PASS" : "FAIL"}`);
  process.exit(problems.length === 0 ? 0 : 1);
})().catch((e) => { console.error("fatal:", e); process.exit(3); });
