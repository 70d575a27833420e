"""`swarm analyse FILE`: recompute a run's numbers from its MCAP recording alone.

Reads finished and truncated recordings (and continuation segments) through
:func:`tools.recording.read_recording`, then rebuilds, without trusting any result the run
wrote:

* **the paths** from the world's step events: ``StepMsg.positions`` at the start of step k is
  ``path[k]``; the final event (``final=True``) carries the last positions. A robot flagged not
  alive keeps its cell while it is away (frozen, restarting); one still away at the end died
  after its last alive step (``died_at``). A step event missing from the recording is
  filled from that step's observations (``ObservationMsg.cell``) or the run result, if recorded;
  a truncated recording simply has fewer steps;
* **coverage** with :func:`swarm.core.metrics.coverage_curve` -- float for float the run result's
  ``coverage`` (the world divides the same integer count by the same H*W) -- and Cov, free
  coverage, Suc, steps to 95/99/100 % of free coverage, per-robot distance, turns, revisits;
* **timing** per step: the robots' own phase split (``MoveMsg.timing``: sense, exchange, token,
  decide, in ms; the slowest robot per phase, as the world reports it) and, from the recorder's
  log times, the time from a step event to the last move of that step and to the next event;
* **bus accounting**: messages and bytes per key (every record, invalid ones too), how many did
  not validate, and per sender the envelope ``seq`` numbers that are missing (gaps) or repeated
  (duplicates), from the raw envelope (:func:`swarm.net.protocol.unpack_envelope`), so even
  invalid-but-ours messages count. Liveliness records carry no envelope and are left out.

Queries and replies count on their own sequence (they are not published samples, so a recorder
never sees them); the published sequence has no holes, and every gap is a lost message.
A normal run has 0 gaps and 0 duplicates for every sender. In a run with a secret, "ours" means signed with the
run's key (recorded in the metadata): forged or unsigned envelopes are counted apart, never
against a sender.

Outputs: a short summary on stdout; ``--json OUT`` (``binswarm.analysis/1``, a superset of SPEC
§6's ``{"steps", "coverage"}``); ``--plots DIR`` (trajectories, coverage, BIN heatmaps at
``--at`` steps, per-step latency); ``--compare FILE2`` (a side-by-side table, and with
``--plots`` both coverage curves and both trajectory maps). Every user mistake is one line on
stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core import metrics as M
from swarm.net import protocol as P
from tools.recording import KIND_LIVELINESS, KIND_SAMPLE, Recording, RecordingError, read_recording

FORMAT = "binswarm.analysis/1"
EXIT_USAGE = 2
PHASES = P.MoveMsg.TIMING_KEYS  # sense, exchange, token, decide
LOG_TIMINGS = ("step_to_last_move_ms", "step_to_next_step_ms")
MAX_LISTED = 50  # missing / duplicate seq numbers listed per sender


class AnalyseError(ValueError):
    """A problem with the request or the recording; str() is one line for the user."""


@dataclass
class Analysis:
    """One recording's numbers: ``doc`` is the JSON; the arrays are kept for the plots."""

    doc: dict[str, Any]
    obstacles: np.ndarray
    paths: list[np.ndarray]
    targets: np.ndarray | None
    params: dict[str, Any] = field(default_factory=dict)
    free_coverage: list[float] = field(default_factory=list)

    @property
    def steps(self) -> int:
        return int(self.doc["steps"])

    @property
    def label(self) -> str:
        return Path(self.doc["file"]).name


# ------------------------------------------------------------------------------ helpers

def _median(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.median(v)) if v else None


def _p95(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.percentile(v, 95)) if v else None


def _int_meta(meta: dict[str, str], key: str) -> int | None:
    try:
        return int(meta[key])
    except (KeyError, ValueError):
        return None


def _grid(rec: Recording):
    """The recorded map (attachment); a generated map can also be rebuilt from its name."""
    try:
        g = rec.grid()
    except ValueError as e:
        raise AnalyseError(f"{rec.path}: the recorded map does not parse: {e}") from None
    if g is not None:
        return g
    spec = rec.meta.get("map", "")
    if spec.startswith("random:"):
        from world.maps import load_map

        try:
            return load_map(spec)
        except ValueError as e:
            raise AnalyseError(f"{rec.path}: no map attached and {spec!r} does not load: {e}") from None
    raise AnalyseError(f"{rec.path}: no map in the recording (attachment map.map missing)")


# ------------------------------------------------------------------------------ bus accounting

def _raw_seq(env: dict) -> int | None:
    """The envelope's sequence number, before validation (None if it has none)."""
    seq = env.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        return None
    return seq


def _sender_stats(entries: list[int]) -> dict[str, Any]:
    counts = Counter(entries)
    dups = sorted(s for s, c in counts.items() if c > 1)
    n_dups = sum(c - 1 for c in counts.values())
    last = max(counts)
    gaps = sorted(set(range(last + 1)) - set(counts))
    return {"count": len(entries), "first_seq": min(counts), "last_seq": last,
            "gaps": len(gaps), "missing": gaps[:MAX_LISTED],
            "duplicates": n_dups, "duplicated": dups[:MAX_LISTED]}


def _is_signed_by(raw: dict, secret: bytes) -> bool:
    try:
        P.check_mac(dict(raw), secret)
        return True
    except P.ProtocolError:
        return False


def _bus_accounting(rec: Recording) -> tuple[dict, dict, dict, dict]:
    limits = rec.limits()
    # A run with a secret signs every envelope: then "ours" means signed with the run's key.
    secret = rec.secret
    messages: dict[str, dict[str, Any]] = {}
    kinds: Counter[str] = Counter()
    per_sender: dict[str, list[int]] = defaultdict(list)
    other = Counter()
    for r in rec.records:
        m = messages.setdefault(r.topic, {"kind": r.kind, "count": 0, "bytes": 0, "invalid": 0})
        m["count"] += 1
        m["bytes"] += len(r.data)
        if r.kind != KIND_SAMPLE:
            continue
        try:
            env = P.decode(r.data, rec.run, r.topic, limits, secret=secret)
            kinds[env.kind] += 1
        except P.ProtocolError:
            m["invalid"] += 1
        try:
            raw = P.unpack_envelope(r.data)
        except P.ProtocolError:
            other["not_an_envelope"] += 1
            continue
        if raw.get("run") != rec.run:
            other["foreign_run"] += 1
            continue
        if secret is not None and not _is_signed_by(raw, secret):
            other["unsigned_or_forged"] += 1
            continue
        sender = raw.get("sender")
        entry = _raw_seq(raw)
        if not isinstance(sender, str) or entry is None:
            other["no_sender_or_seq"] += 1
            continue
        per_sender[sender].append(entry)
    senders = {s: _sender_stats(e) for s, e in sorted(per_sender.items())}
    samples = [m for m in messages.values() if m["kind"] == KIND_SAMPLE]
    totals = {"count": sum(m["count"] for m in samples), "bytes": sum(m["bytes"] for m in samples),
              "invalid": sum(m["invalid"] for m in samples),
              "liveliness": sum(m["count"] for m in messages.values() if m["kind"] == KIND_LIVELINESS),
              "unattributed": dict(other)}
    return dict(sorted(messages.items())), totals, dict(sorted(kinds.items())), senders


# ------------------------------------------------------------------------------ the analysis

def analyse_file(path: str | Path) -> Analysis:
    return analyse_recording(read_recording(path))


def analyse_recording(rec: Recording) -> Analysis:
    grid = _grid(rec)
    obstacles = grid.obstacles
    shape = obstacles.shape
    meta = rec.meta
    robots_meta = _int_meta(meta, "robots")

    steps_ev: dict[int, tuple[Any, P.StepMsg]] = {}
    obs: dict[tuple[int, int], P.ObservationMsg] = {}
    moves: dict[int, dict[int, tuple[Any, P.MoveMsg]]] = defaultdict(dict)
    done: P.DoneMsg | None = None
    for r, env in rec.envelopes():
        m = env.msg
        if isinstance(m, P.StepMsg):
            steps_ev.setdefault(m.step, (r, m))
        elif isinstance(m, P.ObservationMsg):
            obs.setdefault((m.robot, m.step), m)
        elif isinstance(m, P.MoveMsg):
            moves[m.step].setdefault(m.robot, (r, m))
        elif isinstance(m, P.DoneMsg) and done is None:
            done = m
    result = done.result if done is not None and done.ok and done.result else None

    if not steps_ev:
        why = f" (the run failed: {done.reason})" if done is not None and done.reason else ""
        state = ", a truncated file" if rec.truncated else ""
        raise AnalyseError(f"{rec.path}: no step of the run was recorded ({len(rec.records)} records{state}){why}")
    n = robots_meta if robots_meta is not None else len(steps_ev[min(steps_ev)][1].positions)
    steps_ev = {k: ev for k, ev in steps_ev.items() if len(ev[1].positions) == n}
    inside = _inside(shape)
    if not steps_ev or not all(inside(c) for _, m in steps_ev.values() for c in m.positions):
        raise AnalyseError(f"{rec.path}: the step events do not fit the recorded map and robots")
    last = max(steps_ev)
    finished = any(m.final for _, m in steps_ev.values())
    result_paths, result_targets = _trusted_result(result, shape, n)

    # -- paths: step events, else that step's observations, else the recorded run result
    positions: list[list[tuple[int, int]]] = []
    alive: list[list[bool]] = []
    filled: list[int] = []
    for k in range(last + 1):
        ev = steps_ev.get(k)
        if ev is not None:
            positions.append([tuple(p) for p in ev[1].positions])
            alive.append(list(ev[1].alive))
            continue
        prev_alive = alive[-1] if alive else [True] * n
        row: list[tuple[int, int] | None] = []
        for i in range(n):
            o = obs.get((i, k))
            if o is not None and inside(o.cell):
                row.append(o.cell)
            elif result_paths is not None and k < len(result_paths[i]):
                row.append(tuple(result_paths[i][k]))
            elif not prev_alive[i]:
                row.append(positions[-1][i])
            else:
                row.append(None)
        if any(c is None for c in row):
            break  # nothing in the recording says where the robots were: stop here
        positions.append(row)  # type: ignore[arg-type]
        alive.append(prev_alive)
        filled.append(k)
    steps = len(positions) - 1
    paths: list[np.ndarray] = []
    died_at: dict[int, int] = {}
    for i in range(n):
        end = steps
        if not alive[steps][i]:  # gone at the end and never back: it died after its last alive step
            end = max((k for k in range(steps + 1) if alive[k][i]), default=0)
            died_at[i] = end
        paths.append(np.asarray([positions[k][i] for k in range(max(end, -1) + 1)], dtype=np.int64).reshape(-1, 2))

    # -- coverage and the metrics of swarm.core.metrics
    coverage = [float(x) for x in M.coverage_curve(paths, shape, steps)]
    world_cov = [steps_ev[k][1].coverage for k in range(steps + 1) if k in steps_ev]
    world_cov_ok = all(coverage[k] == steps_ev[k][1].coverage for k in range(steps + 1) if k in steps_ev)
    reach = _reachable(grid, meta, positions[0])
    targets = None if result_targets is None else np.asarray(result_targets, dtype=np.int64).reshape(-1, 2)
    rm = M.run_metrics(paths, obstacles, targets if targets is not None else np.zeros((0, 2), np.int64), steps,
                       reachable=reach)
    free_curve = [float(x) for x in M.free_coverage_curve(paths, obstacles, steps, reach)]
    seen_targets = sorted({tuple(t) for (i, k), o in obs.items() if k <= steps for t in o.targets if inside(t)})
    if targets is not None:
        n_targets = len(targets)
        found = M.targets_found(paths, targets, shape, steps)
    else:
        n_targets = _int_meta(meta, "targets")
        found = len(seen_targets)
    suc = (found / n_targets if n_targets else 1.0) if n_targets is not None else None

    robots_doc = []
    for i, p in enumerate(paths):
        entry: dict[str, Any] = {"id": i, "path": [[int(r), int(c)] for r, c in p]}
        if i in died_at:
            entry["died_at"] = died_at[i]
        entry.update({"distance": M.path_distance(p), "turns": M.path_turns(p), "turn_angle": M.turn_angle_total(p),
                      "revisit": M.revisit_rate(p)})
        robots_doc.append(entry)

    # -- timing per step k = 0 .. steps-1
    timing: dict[str, Any] = {ph: [] for ph in PHASES}
    for key in LOG_TIMINGS:
        timing[key] = []
    per_robot: dict[str, dict[str, list[float | None]]] = {str(i): {ph: [] for ph in PHASES} for i in range(n)}
    for k in range(steps):
        mv = moves.get(k, {})
        for ph in PHASES:
            vals = [m.timing[ph] for _, m in mv.values() if ph in m.timing]
            timing[ph].append(max(vals) if vals else None)
            for i in range(n):
                t = mv[i][1].timing.get(ph) if i in mv else None
                per_robot[str(i)][ph].append(t)
        t0 = steps_ev[k][0].log_time if k in steps_ev else None
        t_moves = max((r.log_time for r, _ in mv.values()), default=None)
        t_next = steps_ev[k + 1][0].log_time if k + 1 in steps_ev else None
        timing["step_to_last_move_ms"].append((t_moves - t0) / 1e6 if t0 is not None and t_moves is not None else None)
        timing["step_to_next_step_ms"].append((t_next - t0) / 1e6 if t0 is not None and t_next is not None else None)
    timing["median"] = {key: _median(timing[key]) for key in (*PHASES, *LOG_TIMINGS)}
    timing["p95"] = {key: _p95(timing[key]) for key in (*PHASES, *LOG_TIMINGS)}
    timing["per_robot"] = per_robot
    timing["world"] = done.timing if done is not None else []
    timing["units"] = "ms; phases: the slowest robot per phase (MoveMsg.timing); *_ms: recorder log times"

    messages, totals, kinds, senders = _bus_accounting(rec)

    truncated = bool(rec.truncated or not finished)
    checks: dict[str, Any] = {"coverage_equals_step_events": world_cov_ok and len(world_cov) > 0}
    if result is not None:
        checks["coverage_equals_result"] = coverage == [float(x) for x in result.get("coverage", [])]
        checks["paths_equal_result"] = result_paths is not None and \
            [e["path"] for e in robots_doc] == [[list(c) for c in p] for p in result_paths]
        checks["targets_found_equals_result"] = found == result.get("targets_found")
    doc: dict[str, Any] = {
        "format": FORMAT,
        "file": str(rec.path),
        "segments": rec.segments,
        "run": rec.run,
        "map": {"source": meta.get("map", grid.source), "height": int(shape[0]), "width": int(shape[1])},
        "algorithm": meta.get("algorithm", result.get("algorithm") if result else None),
        "seed": _int_meta(meta, "seed"),
        "steps": steps,
        "steps_budget": _int_meta(meta, "steps"),
        "truncated": truncated,
        "file_truncated": bool(rec.truncated),
        "finished": finished,
        "done": None if done is None else {"ok": done.ok, "reason": done.reason},
        "coverage": coverage,
        "free_coverage": free_curve,
        "robots": robots_doc,
        "targets": None if targets is None else [[int(r), int(c)] for r, c in targets],
        "targets_total": n_targets,
        "targets_seen": [[int(r), int(c)] for r, c in seen_targets],
        "targets_found": int(found),
        "cov": coverage[-1],
        "suc": suc,
        "free_cov": free_curve[-1],
        "revisit": rm.revisit,
        "distance": float(sum(e["distance"] for e in robots_doc)),
        "turns": int(sum(e["turns"] for e in robots_doc)),
        "steps_to": {"95": M.steps_to(free_curve, 0.95), "99": M.steps_to(free_curve, 0.99),
                     "100": M.steps_to(free_curve, 1.0), "curve": "free"},
        "timing": timing,
        "messages": messages,
        "message_totals": totals,
        "message_kinds": kinds,
        "senders": senders,
        "gaps": sum(s["gaps"] for s in senders.values()),
        "duplicates": sum(s["duplicates"] for s in senders.values()),
        "filled_steps": filled,
        "checks": checks,
    }
    try:
        params = rec.params()
    except ValueError:
        params = {}  # unreadable parameters: only the BIN heatmaps need them (they then use the defaults)
    return Analysis(doc, obstacles, paths, targets, params if isinstance(params, dict) else {}, free_curve)


def _inside(shape: tuple[int, ...]):
    h, w = int(shape[0]), int(shape[1])
    return lambda c: 0 <= c[0] < h and 0 <= c[1] < w


def _cells_or_none(v: Any, inside) -> list[tuple[int, int]] | None:
    """A list of on-map [row, col] cells from untrusted JSON, or None if it is anything else."""
    if not isinstance(v, list):
        return None
    out = []
    for c in v:
        if not (isinstance(c, list) and len(c) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in c)):
            return None
        if not inside(c):
            return None
        out.append((c[0], c[1]))
    return out


def _trusted_result(result: dict | None, shape: tuple[int, ...], n: int) -> tuple[list | None, list | None]:
    """The run result's paths and targets, only where they are well-formed (the DoneMsg schema
    checks no more than "a map"): a malformed result is ignored, never a traceback."""
    if not result:
        return None, None
    inside = _inside(shape)
    robots = result.get("robots")
    paths = None
    if isinstance(robots, list) and len(robots) == n and all(isinstance(r, dict) for r in robots):
        paths = [_cells_or_none(r.get("path"), inside) for r in robots]
        paths = None if any(p is None for p in paths) else paths
    return paths, _cells_or_none(result.get("targets"), inside)


def _reachable(grid: Any, meta: dict[str, str], first: list[tuple[int, int]]) -> np.ndarray | None:
    """Free coverage's denominator: free cells reachable from the starts (meta, else step 0)."""
    from world.maps import reachable_mask

    try:
        starts = json.loads(meta["starts"])
    except (KeyError, ValueError):
        starts = [list(c) for c in first]
    try:
        return reachable_mask(grid, np.asarray(starts, dtype=np.int64).reshape(-1, 2))
    except (ValueError, TypeError, IndexError):
        return None


# ------------------------------------------------------------------------------ text

def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.2f} %"


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _opt(x: Any) -> str:
    return "-" if x is None else str(x)


def summary(a: Analysis) -> str:
    d = a.doc
    state = ("TRUNCATED (torn file)" if d["file_truncated"] else "TRUNCATED (no final step)") if d["truncated"] \
        else "finished"
    if d["done"] is not None and not d["done"]["ok"]:
        state += f"; the run failed: {d['done']['reason']}"
    budget = f"/{d['steps_budget']}" if d["steps_budget"] is not None else ""
    tot = d["message_totals"]
    st = d["steps_to"]
    med = d["timing"]["median"]
    found = f"{d['targets_found']}/{_opt(d['targets_total'])}"
    died = [f"robot{r['id']} at step {r['died_at']}" for r in d["robots"] if "died_at" in r]
    lines = [
        f"{a.label}: run {d['run']} ({d['algorithm']}, {len(d['robots'])} robots on {d['map']['source']}, "
        f"seed {_opt(d['seed'])}): {state}",
        f"  steps {d['steps']}{budget}, coverage {_pct(d['cov'])} (free {_pct(d['free_cov'])}), "
        f"targets {found} (Suc {_pct(d['suc'])}), steps to 95/99/100 % free: "
        f"{_opt(st['95'])}/{_opt(st['99'])}/{_opt(st['100'])}",
        f"  step latency median {_ms(med['step_to_next_step_ms'])} ms (to last move {_ms(med['step_to_last_move_ms'])}; "
        + ", ".join(f"{ph} {_ms(med[ph])}" for ph in PHASES) + ")",
        f"  messages {tot['count']} ({tot['bytes'] / 1024:.1f} KiB of payload), {tot['invalid']} invalid, "
        f"{tot['liveliness']} liveliness; {len(d['senders'])} senders: {d['gaps']} gaps, {d['duplicates']} duplicates",
    ]
    for s, v in d["senders"].items():
        if v["gaps"] or v["duplicates"]:
            lines.append(f"    {s}: {v['gaps']} gaps (seq {', '.join(map(str, v['missing'][:10]))}), "
                         f"{v['duplicates']} duplicates")
    if died:
        lines.append("  died: " + ", ".join(died))
    bad = [k for k, ok in d["checks"].items() if not ok]
    if bad:
        lines.append("  MISMATCH: " + ", ".join(bad))
    return "\n".join(lines)


def _compare_rows(a: Analysis) -> list[tuple[str, str]]:
    d = a.doc
    med = d["timing"]["median"]
    st = d["steps_to"]
    return [
        ("file", a.label), ("run", d["run"]), ("map", d["map"]["source"]), ("algorithm", _opt(d["algorithm"])),
        ("seed", _opt(d["seed"])), ("robots", str(len(d["robots"]))), ("steps", str(d["steps"])),
        ("truncated", "yes" if d["truncated"] else "no"),
        ("Cov", _pct(d["cov"])), ("free Cov", _pct(d["free_cov"])), ("Suc", _pct(d["suc"])),
        ("targets found", f"{d['targets_found']}/{_opt(d['targets_total'])}"),
        ("steps to 95/99/100 %", f"{_opt(st['95'])}/{_opt(st['99'])}/{_opt(st['100'])}"),
        ("distance (all robots)", f"{d['distance']:.1f}"), ("turns (all robots)", str(d["turns"])),
        ("revisit rate", f"{d['revisit']:.3f}"),
        ("step latency median ms", _ms(med["step_to_next_step_ms"])),
        ("step to last move median ms", _ms(med["step_to_last_move_ms"])),
        *[(f"{ph} median ms", _ms(med[ph])) for ph in PHASES],
        ("messages", str(d["message_totals"]["count"])), ("payload bytes", str(d["message_totals"]["bytes"])),
        ("invalid", str(d["message_totals"]["invalid"])), ("gaps / duplicates", f"{d['gaps']} / {d['duplicates']}"),
    ]


def compare_table(a: Analysis, b: Analysis) -> str:
    ra, rb = _compare_rows(a), _compare_rows(b)
    w0 = max(len(k) for k, _ in ra)
    w1 = max(len(v) for _, v in ra)
    w2 = max(len(v) for _, v in rb)
    lines = [f"{'':<{w0}}  {'A':<{w1}}  {'B':<{w2}}"]
    lines += [f"{k:<{w0}}  {va:<{w1}}  {vb:<{w2}}" for (k, va), (_, vb) in zip(ra, rb)]
    return "\n".join(lines)


# ------------------------------------------------------------------------------ plots

def parse_at(text: str | None) -> list[int] | None:
    if text is None:
        return None
    out = []
    for part in text.split(","):
        part = part.strip()
        try:
            k = int(part)
        except ValueError:
            raise AnalyseError(f"--at {text!r}: expected comma-separated step numbers, e.g. 10,45") from None
        if k < 0:
            raise AnalyseError(f"--at {text!r}: steps must be >= 0")
        out.append(k)
    if not out:
        raise AnalyseError("--at: no step given")
    return sorted(set(out))


def default_at(steps: int) -> list[int]:
    return sorted({min(10, steps), steps})


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_plots(a: Analysis, out_dir: str | Path, at: list[int] | None = None) -> list[Path]:
    from swarm.planners.base import config_from_dict
    from swarm.sim import bin_snapshots_from_paths
    from tools.plots import pyplot, draw_activity, draw_trajectories

    at = default_at(a.steps) if at is None else at
    too_far = [k for k in at if k > a.steps]
    if too_far:
        raise AnalyseError(f"--at {too_far[0]}: the recording has {a.steps} steps")
    try:
        config = config_from_dict(a.params)
    except (ValueError, TypeError) as e:
        raise AnalyseError(f"{a.doc['file']}: the recorded parameters do not load: {e}") from None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plt = pyplot()
    written = []
    d = a.doc
    title = f"{d['algorithm']}, {len(a.paths)} robots, {d['map']['source']}"

    fig, ax = plt.subplots(figsize=(7, 6.5))
    draw_trajectories(ax, a.obstacles, a.paths, a.steps, a.targets, f"trajectories ({a.steps} steps): {title}")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    written.append(_save(plt, fig, out / "trajectories.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    ks = np.arange(a.steps + 1)
    ax.plot(ks, 100 * np.asarray(d["coverage"]), "-", label="coverage (all cells)")
    ax.plot(ks, 100 * np.asarray(a.free_coverage), "--", label="free coverage (reachable)")
    for lvl in (95, 99, 100):
        ax.axhline(lvl, color="0.8", linewidth=0.8, zorder=0)
    ax.set_xlabel("step")
    ax.set_ylabel("%")
    ax.set_ylim(0, 102)
    ax.set_title(f"coverage: {title}" + (" (truncated)" if d["truncated"] else ""))
    ax.legend(loc="lower right")
    written.append(_save(plt, fig, out / "coverage.png"))

    snapshots = bin_snapshots_from_paths(a.obstacles, a.paths, config, at)
    for k in at:
        fig, ax = plt.subplots(figsize=(6.5, 5.5))
        draw_activity(fig, ax, snapshots[k], f"BIN activity, step {k}", -config.bin.D, config.bin.B)
        for i, p in enumerate(a.paths):
            if k < len(p):
                ax.plot(p[k, 1], p[k, 0], "o", color=plt.get_cmap("tab10")(i % 10), markeredgecolor="w")
        written.append(_save(plt, fig, out / f"bin_step{k}.png"))

    fig, ax = plt.subplots(figsize=(8, 4.5))
    t = d["timing"]
    x = np.arange(a.steps)
    bottom = np.zeros(a.steps)
    for ph in PHASES:
        v = np.asarray([np.nan if y is None else y for y in t[ph]], dtype=float) if a.steps else np.zeros(0)
        v = np.nan_to_num(v)
        ax.bar(x, v, bottom=bottom, label=f"{ph} (slowest robot)", width=0.85)
        bottom += v
    step_ms = np.asarray([np.nan if y is None else y for y in t["step_to_next_step_ms"]], dtype=float)
    ax.plot(x, step_ms, "k.-", label="step event to next (log time)")
    ax.set_xlabel("step")
    ax.set_ylabel("ms")
    ax.set_title(f"per-step latency: {title}")
    ax.legend(fontsize=8)
    written.append(_save(plt, fig, out / "latency.png"))
    return written


def write_compare_plots(a: Analysis, b: Analysis, out_dir: str | Path) -> list[Path]:
    from tools.plots import pyplot, draw_trajectories

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for tag, x, style in (("A", a, "-"), ("B", b, "--")):
        ax.plot(np.arange(x.steps + 1), 100 * np.asarray(x.doc["coverage"]), style,
                label=f"{tag}: {x.label} ({x.doc['algorithm']})")
    ax.set_xlabel("step")
    ax.set_ylabel("coverage %")
    ax.set_ylim(0, 102)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("coverage")
    paths = [_save(plt, fig, out / "compare_coverage.png")]
    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    for ax, tag, x in zip(axes, ("A", "B"), (a, b)):
        draw_trajectories(ax, x.obstacles, x.paths, x.steps, x.targets,
                          f"{tag}: {x.label} ({x.doc['algorithm']}, {x.steps} steps, Cov {_pct(x.doc['cov'])})")
    paths.append(_save(plt, fig, out / "compare_trajectories.png"))
    return paths


# ------------------------------------------------------------------------------ command line

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="an MCAP recording (finished or truncated; run.1.mcap ... follow)")
    parser.add_argument("--json", default=None, metavar="OUT", help=f"write the analysis ({FORMAT}) to OUT")
    parser.add_argument("--plots", default=None, metavar="DIR",
                        help="write trajectories.png, coverage.png, bin_step<K>.png, latency.png (and compare_*.png)")
    parser.add_argument("--at", default=None, metavar="K,K",
                        help="steps of the BIN heatmaps (default: 10 and the last step)")
    parser.add_argument("--compare", default=None, metavar="FILE2", help="put a second recording side by side")


def run(args: argparse.Namespace) -> int:
    try:
        at = parse_at(args.at)
        a = analyse_file(args.file)
        b = analyse_file(args.compare) if args.compare else None
        if at is not None:
            too_far = [k for k in at if k > a.steps]
            if too_far:
                raise AnalyseError(f"--at {too_far[0]}: the recording has {a.steps} steps")
        print(summary(a))
        if b is not None:
            print(summary(b))
            print(compare_table(a, b))
        if args.json:
            doc = dict(a.doc)
            if b is not None:
                doc["compare"] = {k: b.doc[k] for k in ("file", "run", "map", "algorithm", "seed", "steps", "truncated",
                                                        "cov", "suc", "free_cov", "targets_found", "distance", "turns",
                                                        "revisit", "steps_to", "gaps", "duplicates", "coverage")}
                doc["compare"]["timing_median"] = b.doc["timing"]["median"]
            out = Path(args.json)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(_jsonable(doc), indent=1) + "\n")
            print(f"analysis: {out}")
        if args.plots:
            written = write_plots(a, args.plots, at)
            if b is not None:
                written += write_compare_plots(a, b, args.plots)
            print(f"plots: {', '.join(str(p) for p in written)}")
    except (RecordingError, AnalyseError) as e:
        print(f"swarm analyse: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:
        print(f"swarm analyse: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return EXIT_USAGE
    return 0


def _jsonable(x: Any) -> Any:
    """Plain JSON: numpy scalars to Python, NaN/inf to null (JSON has neither)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm analyse", description=__doc__.split("\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
