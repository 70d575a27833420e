"""`swarm analyse FILE`: recompute a run's numbers from its MCAP recording alone.

Reads finished and truncated recordings (and continuation segments) with
:func:`tools.recording.read_recording`, files them once in a :class:`tools.recording.RunIndex`
and rebuilds from that, without trusting any result the run wrote:

* **the paths** from the world's step events: ``StepMsg.positions`` at the start of step k is
  ``path[k]``; the final event (``final=True``) carries the last positions. A robot flagged not
  alive keeps its cell while it is away (frozen, restarting); one still away at the end died
  after its last alive step (``died_at``). A step event missing from the recording is filled
  from that step's observations (``ObservationMsg.cell``) or the run result, if recorded; a
  truncated recording simply has fewer steps;
* **coverage** with :func:`swarm.core.metrics.coverage_curve` -- float for float the run
  result's ``coverage`` list (the world divides the same integer count by the same H*W) -- and
  Cov, free coverage, Suc, steps to 95/99/100 % of free coverage, per-robot distance, turns,
  revisits;
* **timing** per step: the robots' own phase split (``MoveMsg.timing``: sense, exchange, token,
  decide, in ms; the slowest robot per phase, as the world reports it) and, from the recorder's
  log times, the time from a step event to the last move of that step and to the next event;
* **bus accounting**: messages and bytes per key (every record, invalid ones too; with
  ``--chains local`` the parts, ``robot/K/part/J``, kind ``part``, among them), how many did
  not validate, and per sender the envelope ``seq`` numbers that are missing (gaps) or repeated
  (duplicates); an invalid envelope that is still the sender's counts in its sequence.
  Liveliness records carry no envelope and are left out.

Queries and replies count on their own sequence (they are not published samples, so a recorder
never sees them); the published sequence has no holes, and every gap is a lost message. A normal
run has 0 gaps and 0 duplicates for every sender. In a secured run "ours" means carrying the
run's nonce and signed with the sender's certificate, which the run's CA issued for that name
(both recorded in the metadata; older recordings: the run-wide HMAC secret): forged or unsigned
envelopes are counted apart, never against a sender (``provenance``).

Outputs: a short summary on stdout; ``--json OUT`` (``binswarm.analysis/1``: the run result's
``steps`` and ``coverage`` and much more); ``--plots DIR`` (trajectories, coverage, BIN heatmaps
at ``--at`` steps, per-step latency); ``--compare FILE2`` (a side-by-side table, and with
``--plots`` both coverage curves and both trajectory maps). Every user mistake is one line on
stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core import metrics as M
from swarm.net import protocol as P
from swarm.net.recording_format import KIND_LIVELINESS, KIND_SAMPLE, MAP_ATTACHMENT
from swarm.planners.config import config_from_dict
from swarm.sim import bin_snapshots_from_paths
from tools.plots import (activity_legend, draw_activity, draw_trajectories, figure, integer_ticks, robot_colour,
                         robot_legend, save, unsensed_obstacles)
from tools.recording import (Logged, Provenance, Recording, RecordingError, RunIndex, Track, inside_of,
                             read_recording, run_result, run_state, track_of, trusted_result)
from world.maps import GridMap, load_map, reachable_mask

FORMAT = "binswarm.analysis/1"
EXIT_USAGE = 2
PHASES = P.PHASES  # sense, exchange, token, decide (MoveMsg.timing also has the rx counts)
LOG_TIMINGS = ("step_to_last_move_ms", "step_to_next_step_ms")
MAX_LISTED = 50  # missing / duplicate seq numbers listed per sender
DPI = 100  # of the --plots PNGs
LEVELS = (95, 99, 100)  # free coverage, %: steps_to says when each was first reached

Cell = tuple[int, int]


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


def _grid(rec: Recording) -> GridMap:
    """The recorded map (attachment); a generated map can also be rebuilt from its name."""
    try:
        g = rec.grid()
    except ValueError as e:
        raise AnalyseError(f"{rec.path}: the recorded map does not parse: {e}") from None
    if g is not None:
        return g
    spec = rec.meta.get("map", "")
    if spec.startswith("random:"):
        try:
            return load_map(spec)
        except ValueError as e:
            raise AnalyseError(f"{rec.path}: no map attached and {spec!r} does not load: {e}") from None
    raise AnalyseError(f"{rec.path}: no map in the recording (attachment {MAP_ATTACHMENT} missing)")


def _params(rec: Recording) -> dict[str, Any]:
    """The recorded planner parameters; unreadable ones read as none (only the BIN heatmaps need
    them, and they then use the defaults)."""
    try:
        params = rec.params()
    except ValueError:
        return {}
    return params if isinstance(params, dict) else {}


# ------------------------------------------------------------------------------ paths

def _step_events(rec: Recording, index: RunIndex, shape: tuple[int, ...],
                 done: P.DoneMsg | None) -> tuple[int, dict[int, Logged[P.StepMsg]]]:
    """The number of robots (metadata, else the first step event) and the step events that
    place that many robots on the map; an AnalyseError when there are none."""
    events = index.events()
    if not events:
        why = f" (the run failed: {done.reason})" if done is not None and done.reason else ""
        state = ", a truncated file" if rec.truncated else ""
        raise AnalyseError(f"{rec.path}: no step of the run was recorded ({len(rec.records)} records{state}){why}")
    robots = _int_meta(rec.meta, "robots")
    n = robots if robots is not None else len(events[min(events)].msg.positions)
    events = {k: ev for k, ev in events.items() if len(ev.msg.positions) == n}
    inside = inside_of(shape)
    if not events or not all(inside(c) for ev in events.values() for c in ev.msg.positions):
        raise AnalyseError(f"{rec.path}: the step events do not fit the recorded map and robots")
    return n, events


def _robot_paths(track: Track, n: int) -> tuple[list[np.ndarray], dict[int, int]]:
    """Each robot's path, and the step each robot that is gone at the end was last alive (it died
    then: the path stops there)."""
    steps = track.steps
    paths: list[np.ndarray] = []
    died_at: dict[int, int] = {}
    for i in range(n):
        end = steps
        if not track.alive[steps][i]:
            end = max((k for k in range(steps + 1) if track.alive[k][i]), default=0)
            died_at[i] = end
        cells = [track.positions[k][i] for k in range(max(end, -1) + 1)]
        paths.append(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
    return paths, died_at


def _robots_doc(paths: list[np.ndarray], died_at: dict[int, int]) -> list[dict[str, Any]]:
    out = []
    for i, p in enumerate(paths):
        entry: dict[str, Any] = {"id": i, "path": [[int(r), int(c)] for r, c in p]}
        if i in died_at:
            entry["died_at"] = died_at[i]
        entry.update({"distance": M.path_distance(p), "turns": M.path_turns(p), "turn_angle": M.turn_angle_total(p),
                      "revisit": M.revisit_rate(p)})
        out.append(entry)
    return out


# ------------------------------------------------------------------------------ coverage and targets

def _reachable(grid: GridMap, meta: dict[str, str], first: list[Cell]) -> np.ndarray | None:
    """Free coverage's denominator: free cells reachable from the starts (meta, else step 0)."""
    try:
        starts = json.loads(meta["starts"])
    except (KeyError, ValueError):
        starts = [list(c) for c in first]
    try:
        return reachable_mask(grid, np.asarray(starts, dtype=np.int64).reshape(-1, 2))
    except (ValueError, TypeError, IndexError):
        return None


@dataclass
class _Coverage:
    total: list[float]       # covered fraction of all cells, steps 0 .. steps
    free: list[float]        # covered fraction of the reachable free cells
    matches_events: bool     # equal to the coverage every recorded step event announced


def _coverage(grid: GridMap, meta: dict[str, str], paths: list[np.ndarray], track: Track,
              events: dict[int, Logged[P.StepMsg]]) -> _Coverage:
    steps = track.steps
    total = [float(x) for x in M.coverage_curve(paths, grid.obstacles.shape, steps)]
    announced = [k for k in range(steps + 1) if k in events]
    matches = bool(announced) and all(total[k] == events[k].msg.coverage for k in announced)
    reach = _reachable(grid, meta, track.positions[0])
    free = [float(x) for x in M.free_coverage_curve(paths, grid.obstacles, steps, reach)]
    return _Coverage(total, free, matches)


@dataclass
class _Targets:
    targets: np.ndarray | None   # the run result's targets, when it was recorded
    total: int | None            # how many there were (result, else metadata)
    seen: list[Cell]             # the targets the observations reported
    found: int

    @property
    def suc(self) -> float | None:
        if self.total is None:
            return None
        return self.found / self.total if self.total else 1.0

    def doc(self) -> dict[str, Any]:
        return {"targets": None if self.targets is None else [[int(r), int(c)] for r, c in self.targets],
                "targets_total": self.total,
                "targets_seen": [[int(r), int(c)] for r, c in self.seen],
                "targets_found": int(self.found)}


def _targets(index: RunIndex, meta: dict[str, str], paths: list[np.ndarray], shape: tuple[int, ...], steps: int,
             result_targets: list | None) -> _Targets:
    """Targets found: by the paths over the run result's targets, else as many as observed."""
    inside = inside_of(shape)
    seen = sorted({tuple(t) for k, s in index.steps.items() if k <= steps
                   for o in s.observations.values() for t in o.targets if inside(t)})
    if result_targets is None:
        return _Targets(None, _int_meta(meta, "targets"), seen, len(seen))
    targets = np.asarray(result_targets, dtype=np.int64).reshape(-1, 2)
    return _Targets(targets, len(targets), seen, M.targets_found(paths, targets, shape, steps))


# ------------------------------------------------------------------------------ timing

def _timing(index: RunIndex, events: dict[int, Logged[P.StepMsg]], steps: int, n: int,
            done: P.DoneMsg | None) -> dict[str, Any]:
    """Per step k = 0 .. steps-1: the slowest robot per phase, the log-time spans; with medians,
    95th percentiles, every robot's own phases and the world's per-step timing."""
    timing: dict[str, Any] = {ph: [] for ph in PHASES}
    for key in LOG_TIMINGS:
        timing[key] = []
    per_robot: dict[str, dict[str, list[float | None]]] = {str(i): {ph: [] for ph in PHASES} for i in range(n)}
    for k in range(steps):
        moves = index.steps[k].moves if k in index.steps else {}
        for ph in PHASES:
            vals = [m.msg.timing[ph] for m in moves.values() if ph in m.msg.timing]
            timing[ph].append(max(vals) if vals else None)
            for i in range(n):
                per_robot[str(i)][ph].append(moves[i].msg.timing.get(ph) if i in moves else None)
        t0 = events[k].log_time if k in events else None
        t_moves = max((m.log_time for m in moves.values()), default=None)
        t_next = events[k + 1].log_time if k + 1 in events else None
        timing["step_to_last_move_ms"].append(_span_ms(t0, t_moves))
        timing["step_to_next_step_ms"].append(_span_ms(t0, t_next))
    timing["median"] = {key: _median(timing[key]) for key in (*PHASES, *LOG_TIMINGS)}
    timing["p95"] = {key: _p95(timing[key]) for key in (*PHASES, *LOG_TIMINGS)}
    timing["per_robot"] = per_robot
    timing["world"] = done.timing if done is not None else []
    timing["units"] = "ms; phases: the slowest robot per phase (MoveMsg.timing); *_ms: recorder log times"
    return timing


def _span_ms(t0: int | None, t1: int | None) -> float | None:
    return (t1 - t0) / 1e6 if t0 is not None and t1 is not None else None


# ------------------------------------------------------------------------------ bus accounting

def _sender_stats(entries: list[int]) -> dict[str, Any]:
    counts = Counter(entries)
    dups = sorted(s for s, c in counts.items() if c > 1)
    n_dups = sum(c - 1 for c in counts.values())
    last = max(counts)
    gaps = sorted(set(range(last + 1)) - set(counts))
    return {"count": len(entries), "first_seq": min(counts), "last_seq": last,
            "gaps": len(gaps), "missing": gaps[:MAX_LISTED],
            "duplicates": n_dups, "duplicated": dups[:MAX_LISTED]}


def _bus(index: RunIndex) -> dict[str, Any]:
    """The JSON's message statistics: per key, totals, per kind, per sender, gaps, duplicates."""
    messages = {key: t.as_dict() for key, t in sorted(index.topics.items())}
    samples = [m for m in messages.values() if m["kind"] == KIND_SAMPLE]
    totals = {"count": sum(m["count"] for m in samples), "bytes": sum(m["bytes"] for m in samples),
              "invalid": sum(m["invalid"] for m in samples),
              "liveliness": sum(m["count"] for m in messages.values() if m["kind"] == KIND_LIVELINESS),
              "unattributed": dict(index.unattributed)}
    senders = {s: _sender_stats(e) for s, e in sorted(index.sender_seqs.items())}
    return {"messages": messages, "message_totals": totals, "message_kinds": dict(sorted(index.kinds.items())),
            "senders": senders, "gaps": sum(s["gaps"] for s in senders.values()),
            "duplicates": sum(s["duplicates"] for s in senders.values())}


def _provenance(prov: Provenance, index: RunIndex) -> dict[str, Any]:
    """How the run's messages were told from others': Ed25519 signatures checked against the
    recorded certificates of the run's CA (a secured run), the run-wide HMAC (older recordings), or
    nothing but the run id and nonce (an --insecure run)."""
    mode = "certificates" if prov.signed else "hmac" if prov.secret is not None else "none"
    return {"mode": mode, "certificates": sorted(prov.keys or {}), "refused_certificates": prov.refused,
            "unsigned_or_forged": index.unattributed.get("unsigned_or_forged", 0)}


# ------------------------------------------------------------------------------ the analysis

def analyse_file(path: str | Path) -> Analysis:
    return analyse_recording(read_recording(path))


def analyse_recording(rec: Recording) -> Analysis:
    grid = _grid(rec)
    shape = grid.obstacles.shape
    index = RunIndex.of(rec)
    done = index.done.msg if index.done is not None else None
    result = run_result(done)
    n, events = _step_events(rec, index, shape, done)
    result_paths, result_targets = trusted_result(result, shape, n)
    track = track_of(events, index, n, result_paths, inside_of(shape))
    steps = track.steps
    paths, died_at = _robot_paths(track, n)
    robots = _robots_doc(paths, died_at)
    cov = _coverage(grid, rec.meta, paths, track, events)
    targets = _targets(index, rec.meta, paths, shape, steps, result_targets)
    finished = any(ev.msg.final for ev in events.values())
    doc: dict[str, Any] = {
        **_header(rec, grid, result),
        "steps": steps,
        "steps_budget": _int_meta(rec.meta, "steps"),
        "truncated": bool(rec.tail_torn or not finished),
        "file_truncated": bool(rec.tail_torn),  # a torn segment before the last is joined over
        "finished": finished,
        "done": None if done is None else {"ok": done.ok, "reason": done.reason},
        "coverage": cov.total,
        "free_coverage": cov.free,
        "robots": robots,
        **targets.doc(),
        "cov": cov.total[-1],
        "suc": targets.suc,
        "free_cov": cov.free[-1],
        "revisit": M.team_revisit_rate(paths),
        "distance": float(sum(e["distance"] for e in robots)),
        "turns": int(sum(e["turns"] for e in robots)),
        "steps_to": {**{str(p): M.steps_to(cov.free, p / 100) for p in LEVELS}, "curve": "free"},
        "timing": _timing(index, events, steps, n, done),
        **_bus(index),
        "provenance": _provenance(rec.provenance, index),
        "filled_steps": track.filled,
        "checks": _checks(cov, robots, targets, result, result_paths),
    }
    return Analysis(doc, grid.obstacles, paths, targets.targets, _params(rec), cov.free)


def _header(rec: Recording, grid: GridMap, result: dict | None) -> dict[str, Any]:
    """The JSON's first keys: which file, run, map, algorithm and seed."""
    meta = rec.meta
    h, w = grid.obstacles.shape
    return {"format": FORMAT, "file": str(rec.path), "segments": rec.segments, "refetched": rec.refetched,
            "missed_reported": rec.missed(), "run": rec.run,
            "map": {"source": meta.get("map", grid.source), "height": int(h), "width": int(w)},
            "algorithm": meta.get("algorithm", result.get("algorithm") if result else None),
            "seed": _int_meta(meta, "seed")}


def _checks(cov: _Coverage, robots: list[dict[str, Any]], targets: _Targets, result: dict | None,
            result_paths: list | None) -> dict[str, bool]:
    """Whether the recomputed numbers equal what the run announced (step events, run result)."""
    checks = {"coverage_equals_step_events": cov.matches_events}
    if result is not None:
        checks["coverage_equals_result"] = cov.total == [float(x) for x in result.get("coverage", [])]
        checks["paths_equal_result"] = result_paths is not None and \
            [e["path"] for e in robots] == [[list(c) for c in p] for p in result_paths]
        checks["targets_found_equals_result"] = targets.found == result.get("targets_found")
    return checks


# ------------------------------------------------------------------------------ text

def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.2f} %"


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _opt(x: Any) -> str:
    return "-" if x is None else str(x)


def summary(a: Analysis) -> str:
    d = a.doc
    state = run_state(d["file_truncated"], not d["truncated"])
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
        f"  steps {d['steps']}{budget}, coverage {_pct(d['cov'])} of all cells, {_pct(d['free_cov'])} of reachable free cells, "
        f"targets {found} (Suc {_pct(d['suc'])}), steps to 95/99/100 % free: "
        f"{_opt(st['95'])}/{_opt(st['99'])}/{_opt(st['100'])}",
        f"  step latency median {_ms(med['step_to_next_step_ms'])} ms (to last move {_ms(med['step_to_last_move_ms'])}; "
        + ", ".join(f"{ph} {_ms(med[ph])}" for ph in PHASES) + ")",
        f"  messages {tot['count']} ({tot['bytes'] / 1024:.1f} KiB of payload), {tot['invalid']} invalid, "
        f"{tot['liveliness']} liveliness; {len(d['senders'])} senders: {d['gaps']} gaps, {d['duplicates']} duplicates",
    ]
    if d["segments"] > 1 or d["missed_reported"]:
        lines.append(f"  recorded in {d['segments']} segments, joined: {d['refetched']} messages fetched again from "
                     f"the publishers' caches (taken once), {d['missed_reported']} reported missed")
    pv = d["provenance"]
    lines.append({"certificates": f"  provenance: every message checked against its sender's certificate "
                                  f"({len(pv['certificates'])} from the run's CA); {pv['unsigned_or_forged']} "
                                  "unsigned or forged",
                  "hmac": f"  provenance: run-wide HMAC (a recording before secured runs); "
                          f"{pv['unsigned_or_forged']} unsigned or forged",
                  "none": "  provenance: none (an --insecure run: anyone on its bus could have sent any message)",
                  }[pv["mode"]])
    if pv["refused_certificates"]:
        lines.append("    certificates not taken: " + "; ".join(f"{k}: {v}" for k, v in pv["refused_certificates"].items()))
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


#: How each level of ``steps_to`` is drawn in coverage.png: percent -> (colour, line style).
LEVEL_STYLES = dict(zip(LEVELS, (("tab:green", ":"), ("tab:purple", "-."), ("tab:red", "--"))))


def _plot_title(a: Analysis) -> str:
    d = a.doc
    return f"{d['algorithm']}, {len(a.paths)} robots, {d['map']['source']}"


def trajectories_figure(a: Analysis) -> Any:
    """Every robot's whole path on the map; the marker and robot legends stay inside the figure."""
    fig, axes = figure((8.5, 7.8))
    ax = axes[0, 0]
    draw_trajectories(ax, a.obstacles, a.paths, a.steps, a.targets, f"trajectories ({a.steps} steps): {_plot_title(a)}")
    robot_legend(ax)
    return fig


def _level_lines(ax: Any, a: Analysis) -> None:
    """The 95/99/100 % lines, each named with the step the free coverage first reached it."""
    for level, (colour, style) in LEVEL_STYLES.items():
        k = a.doc["steps_to"][str(level)]
        when = f"step {k}" if k is not None else "not reached"
        ax.axhline(level, color=colour, linestyle=style, linewidth=1.0, zorder=0, label=f"{level} % of free cells: {when}")
        if k is not None:
            ax.plot(k, level, "o", color=colour, markersize=4, zorder=3)


def coverage_figure(a: Analysis) -> Any:
    """Coverage of all cells and of the reachable free cells against the step, with the levels
    that ``steps_to`` reads off named in the legend."""
    d = a.doc
    fig, axes = figure((7.5, 5.0))
    ax = axes[0, 0]
    ks = np.arange(a.steps + 1)
    ax.plot(ks, 100 * np.asarray(d["coverage"]), "-", label="coverage (all cells)")
    ax.plot(ks, 100 * np.asarray(a.free_coverage), "--", label="free coverage (reachable)")
    _level_lines(ax, a)
    integer_ticks(ax.xaxis)
    ax.set_xlabel("step")
    ax.set_ylabel("coverage %")
    ax.set_ylim(0, 102)
    ax.set_title(f"coverage: {_plot_title(a)}" + (" (truncated)" if d["truncated"] else ""))
    ax.legend(loc="lower right", fontsize=8)
    return fig


def bin_figure(a: Analysis, k: int, Q: np.ndarray, vmin: float, vmax: float) -> Any:
    """The BIN activity at step k with every robot's cell then: white-edged markers that stand
    out from the colour map, named in a legend below with the never-sensed obstacle cells."""
    fig, axes = figure((7.2, 7.2))
    ax = axes[0, 0]
    hidden = unsensed_obstacles(a.obstacles, a.paths, k)
    draw_activity(fig, ax, Q, f"BIN activity, step {k}: {_plot_title(a)}", vmin, vmax, hidden, legend=False)
    size = float(np.clip(160 / max(Q.shape), 6.0, 10.0))
    robots = []
    for i, p in enumerate(a.paths):
        if k < len(p):
            ax.plot(p[k, 1], p[k, 0], "o", color="k", markersize=size + 2.5, zorder=5)  # a ring on pale cells
            robots += ax.plot(p[k, 1], p[k, 0], "o", color=robot_colour(i, len(a.paths)), markersize=size,
                              markeredgecolor="w", markeredgewidth=1.6, zorder=6, label=f"robot {i}")
    activity_legend(ax, hidden, robots)
    return fig


def latency_figure(a: Analysis) -> Any:
    """Per step, the slowest robot's phases stacked, against the step-to-step time in the log."""
    fig, axes = figure((8, 4.8))
    ax = axes[0, 0]
    t = a.doc["timing"]
    x = np.arange(a.steps)
    bottom = np.zeros(a.steps)
    for ph in PHASES:
        v = np.asarray([np.nan if y is None else y for y in t[ph]], dtype=float) if a.steps else np.zeros(0)
        v = np.nan_to_num(v)
        ax.bar(x, v, bottom=bottom, label=f"{ph} (slowest robot)", width=0.85)
        bottom += v
    step_ms = np.asarray([np.nan if y is None else y for y in t["step_to_next_step_ms"]], dtype=float)
    ax.plot(x, step_ms, "k.-", label="step event to next (log time)")
    integer_ticks(ax.xaxis)
    ax.set_xlabel("step")
    ax.set_ylabel("ms")
    ax.set_title(f"per-step latency: {_plot_title(a)}")
    ax.legend(fontsize=8)
    return fig


def write_plots(a: Analysis, out_dir: str | Path, at: list[int] | None = None) -> list[Path]:
    at = default_at(a.steps) if at is None else at
    too_far = [k for k in at if k > a.steps]
    if too_far:
        raise AnalyseError(f"--at {too_far[0]}: the recording has {a.steps} steps")
    try:
        config = config_from_dict(a.params)
    except (ValueError, TypeError) as e:
        raise AnalyseError(f"{a.doc['file']}: the recorded parameters do not load: {e}") from None
    out = Path(out_dir)  # (save makes the folder)
    written = [save(trajectories_figure(a), out / "trajectories.png", DPI),
               save(coverage_figure(a), out / "coverage.png", DPI)]
    snapshots = bin_snapshots_from_paths(a.obstacles, a.paths, config, at)
    for k in at:
        fig = bin_figure(a, k, snapshots[k], -config.bin.D, config.bin.B)
        written.append(save(fig, out / f"bin_step{k}.png", DPI))
    written.append(save(latency_figure(a), out / "latency.png", DPI))
    return written


def compare_coverage_figure(a: Analysis, b: Analysis) -> Any:
    """Both runs' coverage of all cells on one axis."""
    fig, axes = figure((7.5, 4.8))
    ax = axes[0, 0]
    for tag, x, style in (("A", a, "-"), ("B", b, "--")):
        ax.plot(np.arange(x.steps + 1), 100 * np.asarray(x.doc["coverage"]), style,
                label=f"{tag}: {x.label} ({x.doc['algorithm']})")
    integer_ticks(ax.xaxis)
    ax.set_xlabel("step")
    ax.set_ylabel("coverage % (all cells)")
    ax.set_ylim(0, 102)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("coverage")
    return fig


def compare_trajectories_figure(a: Analysis, b: Analysis) -> Any:
    """Both runs' maps side by side, each with its marker legend; the robot legend once when the
    runs have as many robots (the same colours), else beside each map."""
    fig, axes = figure((14, 7.2), 1, 2)
    for ax, tag, x in zip(axes[0], ("A", "B"), (a, b)):
        draw_trajectories(ax, x.obstacles, x.paths, x.steps, x.targets,
                          f"{tag}: {x.label} ({x.doc['algorithm']}, {x.steps} steps, Cov {_pct(x.doc['cov'])})")
    for ax in axes[0] if len(a.paths) != len(b.paths) else axes[0, 1:]:
        robot_legend(ax)
    return fig


def write_compare_plots(a: Analysis, b: Analysis, out_dir: str | Path) -> list[Path]:
    out = Path(out_dir)
    return [save(compare_coverage_figure(a, b), out / "compare_coverage.png", DPI),
            save(compare_trajectories_figure(a, b), out / "compare_trajectories.png", DPI)]


# ------------------------------------------------------------------------------ command line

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
