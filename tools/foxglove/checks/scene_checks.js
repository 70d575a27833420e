// What binswarm's /robots SceneUpdates must look like (swarm/net/scene.py), checked on decoded
// messages with snake_case field names, the live ones (live_client.js) and the exported ones
// (check_export.js) alike:
//   * entity ids: robot/<i>, trail/<i>/<piece>, plan/<i>, route/<i>, targets -- nothing else;
//   * a trail piece holds at most 10 steps (+ the cell before, so that pieces join up), its
//     metadata robot matches its id, and its line (if any) has one point per cell;
//   * every entity has its timestamp and its lifetime set (message fields, so an unset one decodes
//     as null), unless the caller checks presence itself (check_export.js does, for every field);
//   * keyframes: at every step that is a multiple of 50 (from 50 to the last step seen) some
//     update holds every robot's trail pieces 0..step/10 and the targets entity.
"use strict";

const TRAIL_PIECE = 10;
const KEYFRAME = 50;
const ID = /^(?:(robot|plan|route)\/(\d+)|(trail)\/(\d+)\/(\d+)|(targets))$/;

function meta(entity) {
  return Object.fromEntries((entity.metadata ?? []).map((kv) => [kv.key, kv.value]));
}

class SceneTracker {
  constructor({ presence = true } = {}) {
    this.presence = presence;
    this.problems = [];
    this.updates = 0;
    this.entities = 0;
    this.deletions = 0;
    this.ids = new Map();        // id -> times seen
    this.deleted = new Map();    // id -> times deleted
    this.maxStep = -1;
    this.keyframes = new Map();  // step -> first "where" of an update that holds it all
    this.maxEntitiesPerUpdate = 0;
    this.maxTrailEntitiesOutsideKeyframes = 0;
    this.absent = {};            // "timestamp"/"lifetime" -> count
    this.streamStep = -1;        // the latest robot step seen so far in the stream
    this.plansAt = new Map();    // that step -> plan entities that came while it was the latest
  }

  problem(s) { if (this.problems.length < 100) this.problems.push(s); }

  add(update, where) {
    this.updates++;
    const ents = update.entities ?? [];
    this.entities += ents.length;
    this.deletions += (update.deletions ?? []).length;
    this.maxEntitiesPerUpdate = Math.max(this.maxEntitiesPerUpdate, ents.length);
    for (const d of update.deletions ?? []) this.deleted.set(d.id, (this.deleted.get(d.id) ?? 0) + 1);
    const robotSteps = new Map();  // robot -> set of steps (a live update may merge several steps)
    const pieces = new Map();      // robot -> set of trail pieces
    let targets = false, trailEntities = 0;
    for (const e of ents) {
      this.ids.set(e.id, (this.ids.get(e.id) ?? 0) + 1);
      if (this.presence) {
        for (const f of ["timestamp", "lifetime"]) {
          if (e[f] == null) {
            this.absent[f] = (this.absent[f] ?? 0) + 1;
            if (this.absent[f] === 1) this.problem(`${where}: entity ${e.id}: ${f} absent (unset message field)`);
          }
        }
      }
      const m = ID.exec(e.id);
      if (!m) { this.problem(`${where}: entity id ${JSON.stringify(e.id)} is none of robot/<i>, trail/<i>/<p>, plan/<i>, route/<i>, targets`); continue; }
      const md = meta(e);
      if (m[1] === "robot") {
        const step = Number(md.step);
        if (!Number.isInteger(step)) this.problem(`${where}: ${e.id}: metadata step ${JSON.stringify(md.step)}`);
        else {
          if (!robotSteps.has(m[2])) robotSteps.set(m[2], new Set());
          robotSteps.get(m[2]).add(step);
          this.maxStep = Math.max(this.maxStep, step);
          this.streamStep = Math.max(this.streamStep, step);
        }
      } else if (m[3] === "trail") {
        trailEntities++;
        const robot = m[4], piece = Number(m[5]), cells = Number(md.cells);
        if (md.robot !== robot) this.problem(`${where}: ${e.id}: metadata robot ${JSON.stringify(md.robot)}`);
        const most = piece === 0 ? TRAIL_PIECE : TRAIL_PIECE + 1;
        if (!(cells >= 1 && cells <= most)) this.problem(`${where}: ${e.id}: ${md.cells} cells, expected 1..${most}`);
        const lines = e.lines ?? [];
        if (cells >= 2 && (lines.length !== 1 || (lines[0].points ?? []).length !== cells)) {
          this.problem(`${where}: ${e.id}: ${cells} cells but ${lines.length} lines with ${lines.map((l) => (l.points ?? []).length)} points`);
        }
        if (!pieces.has(robot)) pieces.set(robot, new Set());
        pieces.get(robot).add(piece);
      } else if (m[6] === "targets") targets = true;
      else if (m[1] === "plan") this.plansAt.set(this.streamStep, (this.plansAt.get(this.streamStep) ?? 0) + 1);
    }
    const steps = new Set([...robotSteps.values()].flatMap((s) => [...s]));
    let isKeyframe = false;
    for (const s of steps) {
      if (s === 0 || s % KEYFRAME !== 0 || this.keyframes.has(s)) continue;
      const last = Math.floor(s / TRAIL_PIECE);
      const whole = targets && robotSteps.size > 0 && [...robotSteps.keys()].every((r) => {
        const got = pieces.get(r) ?? new Set();
        for (let p = 0; p <= last; p++) if (!got.has(p)) return false;
        return true;
      });
      if (whole) { this.keyframes.set(s, where); isKeyframe = true; }
    }
    if (!isKeyframe && ![...steps].some((s) => s % KEYFRAME === 0)) {
      this.maxTrailEntitiesOutsideKeyframes = Math.max(this.maxTrailEntitiesOutsideKeyframes, trailEntities);
    }
  }

  finish() {
    const missing = [];
    for (let s = KEYFRAME; s <= this.maxStep; s += KEYFRAME) if (!this.keyframes.has(s)) missing.push(s);
    if (missing.length) this.problem(`no keyframe (every robot's trail pieces 0..step/10 and targets in one update) at step(s) ${missing.join(", ")}`);
    const kinds = {}, perKind = {};
    for (const [id, n] of this.ids) {
      const m = ID.exec(id);
      const k = !m ? "other" : m[1] ?? m[3] ?? m[6];
      kinds[k] = (kinds[k] ?? 0) + 1;
      perKind[k] = (perKind[k] ?? 0) + n;
    }
    // steps with fewer plan entities than robots (a plan comes with each robot's move; a live
    // viewer follows the moves only while a client wants /robots): information, not a problem
    const robots = [...this.ids.keys()].filter((id) => id.startsWith("robot/")).length;
    const fewPlans = [];
    for (let s = 0; s < this.maxStep; s++) {
      const n = this.plansAt.get(s) ?? 0;
      if (n < robots) fewPlans.push(`${s}:${n}`);
    }
    const sortIds = (ids) => [...ids].sort((a, b) => a.localeCompare(b, "en", { numeric: true }));
    return {
      problems: this.problems,
      summary: {
        updates: this.updates, entities: this.entities, deletions: this.deletions,
        distinct_ids_by_kind: kinds,
        entities_by_kind: perKind,
        entities_by_id: Object.fromEntries(sortIds(this.ids.keys()).map((id) => [id, this.ids.get(id)])),
        ids: sortIds(this.ids.keys()),
        deleted_ids: sortIds(this.deleted.keys()),
        last_robot_step: this.maxStep,
        keyframes: Object.fromEntries([...this.keyframes].sort((a, b) => a[0] - b[0])),
        max_entities_per_update: this.maxEntitiesPerUpdate,
        max_trail_entities_per_update_outside_keyframes: this.maxTrailEntitiesOutsideKeyframes,
        absent: this.absent,
        steps_with_fewer_plans_than_robots: fewPlans,
      },
    };
  }
}

module.exports = { SceneTracker, TRAIL_PIECE, KEYFRAME };
