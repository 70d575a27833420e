"""`swarm bench`: the paper's Tables III and IV on seeded generated maps, and `--timing`.

Tables (the default mode)
-------------------------
* Table III: 20x20, 45 steps, 60 targets, N = 2, 3, 4, 5 robots.
* Table IV: 4 robots, 50 targets, W x H = 20x20/45, 40x20/90, 40x30/135, 40x40/180 steps
  (W columns, H rows).

Trial ``i`` of every row runs on the generated map ``random:WxH:seed={1000+i}`` with scenario
seed ``i`` (starts and targets are drawn from that seed by :func:`world.scenario.build_scenario`),
so every algorithm sees exactly the same instances; the JSON output records them per trial.
Work is split into (row, algorithm, batch of ``--chunk`` trials) tasks run in a spawn-context
process pool. The default algorithms are all registered ones, the known-map ``oracle`` (the
achievable bound) included. Per (row, algorithm) we report Cov_ave %, Std (fraction, N-1),
Suc_ave % (the paper's eqs. 24-26) and free coverage at the paper's step limit; median steps to
95 %/100 % free coverage and median / mean steps to 100 % of *all* cells (obstacle cells count:
they are searched when sensed from a neighbour; generated maps make every cell coverable), each
over the runs that reach it (with how many did); and the mean planner decision time per robot
per step within the limit.

Steps past the limit: every trial runs once with ``--extend`` (3) times the paper's step budget
and stops as soon as the limit is passed and every cell is searched (nothing can change after
that). The numbers at the limit are read off that run: a planner's first ``limit`` decisions do
not depend on the budget -- except for planners that read it (``reads_budget``: the oracle and binswarm),
which get a run with the paper's budget for them and, if that run did not search everything,
a second run with the extended budget for the steps-to numbers. Rows that share maps, robots and
steps and differ only in the number of targets (Table III N = 4 and Table IV 20x20) share their
runs: no planner sees the targets, so only Suc is recomputed per row. Per table, a side-by-side
table puts ``binswarm``, ``frontier``, ``proposed`` and ``oracle`` (those that ran) next to each
other with the naive bound ceil((cells - 9 N) / (5 N)).

The paper's maps are not published ("complex obstacles with narrow passages"), so our numbers
come from different maps; the paper's are printed beside ours for reference (tools/paper.py).

Timing (`--timing`)
-------------------
For each grid x robot count (combos where the robots' windows would cover more than half the
map are skipped) one seeded scenario runs ``--timing-steps`` steps in *this* process (no pool, so
nothing competes for the CPU). The loop is :func:`swarm.sim.simulate`'s, written out here
with :func:`swarm.sim.decide_step` and :func:`swarm.sim.share` so each part can be timed with
``time.perf_counter``:

* per robot decision: one ``Planner.decide`` call (for ``proposed`` this includes planning on
  the VBIN and the VBIN update handed to the next robot; the first robot's call also carries
  ``begin_step``, the VBIN copy);
* per swarm step: the whole decision chain (order, legality, every robot's decision) plus
  sharing the observations and the BIN update, i.e. one full lockstep step except the world's
  own work (sensing and move arbitration).

The loop reproduces ``simulate`` exactly (the tests check identical coverage), and the paper's
6.7 ms per robot decision (MATLAB, 2.9 GHz) is printed beside ours. Benchmarks are not tests:
nothing here asserts timings.

The other modes live in their own modules: ``--swarm`` (tools/bench_swarm.py), ``--faults``
(tools/bench_faults.py) and ``--sight`` (tools/bench_sight.py: binswarm knowing the true
obstacles further than its robots sensed, against the oracle).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from swarm.planners.base import Decision, DecisionContext, Planner, PlannerConfig
from tools.paper import PAPER_ALGORITHMS, PAPER_DECISION_MS, TABLE3, TABLE3_SETUP, TABLE4, TABLE4_SETUP, paper_result

FORMAT = "binswarm.bench/1"
TIMING_FORMAT = "binswarm.timing/1"
MAP_SEED_BASE = 1000  # trial i runs on random:WxH:seed={MAP_SEED_BASE + i}
DEFAULT_OUT = "out/bench"
DEFAULT_TRIALS = 50
DEFAULT_CHUNK = 10
EXTEND = 3  # runs go on to this many times the paper's step limit, for the steps-to columns
DEFAULT_TIMING_GRIDS = "20x20,40x40,100x100,200x200"
DEFAULT_TIMING_ROBOTS = "2,4,8,16,50"
DEFAULT_TIMING_STEPS = 30
TIMING_TARGET_ROBOT_MS = 0.35  # proposed, L = 3, 40x40, per robot decision
TIMING_TARGET_STEP_MS = 2.0  # proposed, L = 3, 40x40, per 4-robot swarm step incl. the BIN update
EXIT_USAGE = 2
EXIT_FAILURE = 1
DASH = "—"


class BenchError(ValueError):
    """Bad bench input; str() is one line (run() prints it and returns exit code 2)."""


class AlgorithmUnavailable(RuntimeError):
    """A registered algorithm whose module cannot be imported (exit code 1)."""


# --------------------------------------------------------------------------- rows


@dataclass(frozen=True)
class Row:
    """One row of Table III or IV: the setting every trial and algorithm of the row shares."""

    table: int
    width: int
    height: int
    steps: int
    robots: int
    targets: int

    @property
    def size(self) -> str:
        return f"{self.width}x{self.height}"

    @property
    def key(self) -> int | tuple[int, int]:
        """The paper's row key: N for Table III, (W, H) for Table IV."""
        return self.robots if self.table == 3 else (self.width, self.height)

    @property
    def label(self) -> str:
        return f"N={self.robots}" if self.table == 3 else self.size

    @property
    def row_id(self) -> str:
        """What ``--rows`` matches: ``3:N`` for Table III, ``4:WxH`` for Table IV."""
        return f"3:{self.robots}" if self.table == 3 else f"4:{self.size}"

    def map_spec(self, trial: int) -> str:
        return f"random:{self.size}:seed={MAP_SEED_BASE + trial}"

    def cost(self) -> float:
        """Rough relative cost of one run, to submit the biggest tasks first."""
        return self.steps * self.robots * (1.0 + self.width * self.height / 400.0)


def table_rows(table: int) -> list[Row]:
    if table == 3:
        s = TABLE3_SETUP
        return [Row(3, s["width"], s["height"], s["steps"], n, s["targets"]) for n in TABLE3]
    if table == 4:
        s = TABLE4_SETUP
        return [Row(4, w, h, steps, s["robots"], s["targets"]) for (w, h), (steps, _) in TABLE4.items()]
    raise BenchError(f"--tables: unknown table {table}: choose 3 and/or 4")


def select_rows(tables: Sequence[int], rows: Sequence[str] | None = None) -> list[Row]:
    """The rows of the chosen tables, optionally restricted to ``rows`` ids (``3:4``, ``4:40x20``)."""
    out = [r for t in tables for r in table_rows(t)]
    if rows:
        known = {r.row_id: r for t in (3, 4) for r in table_rows(t)}
        for rid in rows:
            if rid not in known:
                raise BenchError(f"--rows: unknown row {rid!r}: choose from {', '.join(known)}")
        out = [r for r in out if r.row_id in set(rows)]
        if not out:
            raise BenchError(f"--rows {','.join(rows)} selects no row of --tables {','.join(map(str, tables))}")
    return out


# --------------------------------------------------------------------------- timed planner


class TimedPlanner(Planner):
    """Wraps a planner and records the wall time of every ``decide`` call (seconds).

    ``begin_step`` (run by the first robot of a step's order) is added to that robot's decision,
    since it is part of what that robot computes before moving.
    """

    def __init__(self, inner: Planner) -> None:
        self.inner = inner
        self.config = inner.config
        self.name = inner.name  # type: ignore[misc]
        self.distributed = inner.distributed  # type: ignore[misc]
        self.times: list[float] = []
        self._pending = 0.0

    def begin_step(self, token, ctx: DecisionContext) -> None:
        t = time.perf_counter()
        self.inner.begin_step(token, ctx)
        self._pending += time.perf_counter() - t

    def decide(self, ctx: DecisionContext, token, legal: np.ndarray) -> Decision:
        t = time.perf_counter()
        decision = self.inner.decide(ctx, token, legal)
        self.times.append(time.perf_counter() - t + self._pending)
        self._pending = 0.0
        return decision

    def __getattr__(self, name: str) -> Any:  # anything else a planner exposes
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)


# --------------------------------------------------------------------------- one batch (worker)


@lru_cache(maxsize=512)
def _grid(spec: str):
    from world.maps import load_map

    return load_map(spec)


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


def reads_budget(algorithm: str) -> bool:
    """Whether a planner's decisions depend on the step budget (``Planner.reads_budget``: the
    known-map ``oracle`` and ``binswarm``); every other planner decides the same whatever the budget."""
    from swarm.planners import planner_class

    return planner_class(algorithm).reads_budget


def _jsonable(value: Any) -> Any:
    try:
        json.dumps(value)
        return value
    except (TypeError, ValueError):
        return None


def run_trial(row: Row, algorithm: str, trial: int, config: PlannerConfig | None = None,
              extend: int = EXTEND) -> tuple[dict, Any]:
    """One trial of ``algorithm`` on ``row``: (JSON-able record, RunMetrics); see :func:`run_trials`."""
    record, m, _ = run_trials(row, algorithm, trial, config, extend)
    return record, m


def run_trials(row: Row, algorithm: str, trial: int, config: PlannerConfig | None = None, extend: int = EXTEND,
               twins: Sequence[Row] = (), make: Callable[[], Planner] | None = None
               ) -> tuple[dict, Any, dict[str, tuple[dict, Any]]]:
    """One trial of ``algorithm`` on ``row``: (JSON-able record, RunMetrics, the same for each twin).

    The run goes on to ``extend`` times the paper's step limit, so that the steps to 95/99/100 %
    (free cells) and to 100 % of all cells can be read past the limit; it stops as soon as every
    cell is searched and the limit is passed (nothing can change after that). Cov, Suc, free
    coverage, distance, turns, revisits and the decision time are read at the paper's limit,
    from the same run: a planner's first ``limit`` decisions do not depend on the budget.
    A planner that reads the budget (``reads_budget``: the oracle, binswarm) gets a run with the paper's
    budget for those, and a second one with the extended budget for the steps-to numbers unless
    the first one already searched every cell.

    ``twins``: rows with the same maps, robots and steps that differ only in the number of targets
    (Table III N = 4 and Table IV 20x20). Planners never see the targets (a belief holds searched
    cells and obstacles only), so the paths are the same and only Suc is recomputed for each twin
    from these paths and its own targets: one simulation serves both rows.
    """
    import dataclasses as dc

    from swarm.core.metrics import free_coverage_curve, run_metrics, steps_to
    from swarm.planners import make_planner
    from world.scenario import build_scenario
    from world.maps import reachable_mask

    config = config or PlannerConfig()
    make = make or (lambda: make_planner(algorithm, config))  # ``make``: a planner built another way (--sight)
    spec = row.map_spec(trial)
    grid = _grid(spec)
    limit = row.steps

    def scenario_with(steps: int):
        return build_scenario(spec, robots=row.robots, steps=steps, seed=trial, targets=row.targets, grid=grid)

    scenario = scenario_with(extend * limit)
    started, cpu_started = time.perf_counter(), time.process_time()
    planner = TimedPlanner(make())
    if reads_budget(algorithm):
        at_limit = timed_run(scenario_with(limit), algorithm, config, planner)
        runs = [at_limit]
        if at_limit["coverage"][-1] >= 1.0:
            long = at_limit
        else:
            long = timed_run(scenario, algorithm, config, TimedPlanner(make()), stop_covered_after=limit)
            runs.append(long)
    else:
        at_limit = long = timed_run(scenario, algorithm, config, planner, stop_covered_after=limit)
        runs = [at_limit]
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    reach = reachable_mask(grid, scenario.starts)
    paths = [np.asarray(p, dtype=np.int64) for p in at_limit["paths"]]
    m = run_metrics(paths, grid.obstacles, scenario.targets, limit, reachable=reach)
    coverage = at_limit["coverage"][:limit + 1]
    free_curve = free_coverage_curve(paths, grid.obstacles, limit, reach)
    steps_run = len(long["coverage"]) - 1
    long_paths = [np.asarray(p, dtype=np.int64) for p in long["paths"]]
    long_free = free_coverage_curve(long_paths, grid.obstacles, steps_run, reach)
    m = dc.replace(m, steps_to_95=steps_to(long_free, 0.95), steps_to_99=steps_to(long_free, 0.99),
                   steps_to_100=steps_to(long_free, 1.0))
    warnings = []
    if abs(m.cov - coverage[-1]) > 1e-9:
        warnings.append(f"{algorithm} {row.row_id} trial {trial}: coverage from paths {m.cov:.6f} "
                        f"!= simulator's {coverage[-1]:.6f}")
    times = planner.times[: row.robots * limit]  # decisions within the paper's limit
    inner = getattr(planner, "inner", None)
    record = {
        "trial": trial,
        "map": spec,
        "seed": trial,
        "starts": [[int(r), int(c)] for r, c in scenario.starts],
        "targets": [[int(r), int(c)] for r, c in scenario.targets],
        "free_cells_reachable": int(reach.sum()),
        "cov": m.cov,
        "free_cov": m.free_cov,
        "suc": m.suc,
        "targets_found": int(round(m.suc * len(scenario.targets))),
        "extended_steps": extend * limit,
        "steps_run": steps_run,
        "steps_to_95": m.steps_to_95,
        "steps_to_99": m.steps_to_99,
        "steps_to_100": m.steps_to_100,
        "steps_to_100_all": steps_to(long["coverage"], 1.0),
        "steps_to_95_total": steps_to(long["coverage"], 0.95),
        "revisit": m.revisit,
        "distance": m.distance,
        "turns": m.turns,
        "decisions": len(times),
        "decision_ms_mean": 1e3 * float(np.mean(times)) if times else None,
        "decision_ms_total": 1e3 * float(np.sum(times)),
        "setup_ms": 1e3 * sum(r["setup_s"] for r in runs),
        "runs": len(runs),
        "planner_info": _jsonable(getattr(inner, "info", None)),
        "wall_s": wall,
        "cpu_s": cpu,
        "coverage": [round(float(x), 6) for x in coverage],
        "free_coverage": [round(float(x), 6) for x in free_curve],
        "warnings": warnings,
    }
    twin_results: dict[str, tuple[dict, Any]] = {}
    for twin in twins:
        if (twin.width, twin.height, twin.steps, twin.robots) != (row.width, row.height, row.steps, row.robots):
            raise ValueError(f"row {twin.row_id} is no twin of {row.row_id}")
        targets = build_scenario(spec, robots=row.robots, steps=limit, seed=trial, targets=twin.targets,
                                 grid=grid).targets
        tm = run_metrics(paths, grid.obstacles, targets, limit, reachable=reach)
        tm = dc.replace(tm, steps_to_95=m.steps_to_95, steps_to_99=m.steps_to_99, steps_to_100=m.steps_to_100)
        twin_results[twin.row_id] = (record | {
            "targets": [[int(r), int(c)] for r, c in targets], "suc": tm.suc,
            "targets_found": int(round(tm.suc * len(targets))), "same_run_as": row.row_id,
            "wall_s": 0.0, "cpu_s": 0.0}, tm)
    return record, m, twin_results


def run_batch(row: Row, algorithm: str, trials: Sequence[int], config: PlannerConfig | None = None,
              extend: int = EXTEND, twins: Sequence[Row] = ()) -> dict:
    """A pool task: several trials of one (row, algorithm) and its twins. Top-level so spawn can pickle it."""
    records, metrics = [], []
    twin_out: dict[str, dict[str, list]] = {t.row_id: {"records": [], "metrics": []} for t in twins}
    for i in trials:
        rec, m, tw = run_trials(row, algorithm, i, config, extend, twins)
        records.append(rec)
        metrics.append(m)
        for rid, (trec, tm) in tw.items():
            twin_out[rid]["records"].append(trec)
            twin_out[rid]["metrics"].append(tm)
    return {"row": row, "algorithm": algorithm, "records": records, "metrics": metrics, "twins": twin_out,
            "pid": os.getpid()}


def twin_groups(rows: Sequence[Row]) -> list[tuple[Row, list[Row]]]:
    """Rows grouped by what the simulation depends on (map size, steps, robots): (first, twins)."""
    groups: dict[tuple[int, int, int, int], list[Row]] = {}
    for r in rows:
        groups.setdefault((r.width, r.height, r.steps, r.robots), []).append(r)
    return [(g[0], g[1:]) for g in groups.values()]


# --------------------------------------------------------------------------- summaries


def summarise(row: Row, algorithm: str, records: list[dict], metrics: list) -> dict:
    from swarm.core.metrics import aggregate

    records = sorted(records, key=lambda r: r["trial"])
    agg = aggregate(metrics)
    s95 = [r["steps_to_95"] for r in records if r["steps_to_95"] is not None]
    s100_all = [r["steps_to_100_all"] for r in records if r["steps_to_100_all"] is not None]
    setup = [r["setup_ms"] for r in records]
    decisions = sum(r["decisions"] for r in records)
    dec_total = sum(r["decision_ms_total"] for r in records)
    paper = paper_result(row.table, row.key, algorithm)
    curves = np.array([r["coverage"] for r in records], dtype=float)
    free_curves = np.array([r["free_coverage"] for r in records], dtype=float)
    return {
        "table": row.table,
        "row": row.row_id,
        "label": row.label,
        "size": row.size,
        "width": row.width,
        "height": row.height,
        "steps": row.steps,
        "robots": row.robots,
        "targets": row.targets,
        "algorithm": algorithm,
        "trials": agg.n,
        "cov_ave": 100.0 * agg.cov_ave,
        "std": agg.std,
        "suc_ave": 100.0 * agg.suc_ave,
        "free_cov_ave": 100.0 * float(np.mean([r["free_cov"] for r in records])),
        "steps95_median": _median(s95),
        "reached95": len(s95),
        "steps100_median": agg.steps_to_100_median,
        "reached100": agg.reached_100,
        "steps100_all_median": _median(s100_all),
        "steps100_all_mean": float(np.mean(s100_all)) if s100_all else None,
        "reached100_all": len(s100_all),
        "extended_steps": records[0]["extended_steps"] if records else None,
        "paper_cov": paper.cov if paper else None,
        "paper_std": paper.std if paper else None,
        "paper_suc": paper.suc if paper else None,
        "decision_ms": dec_total / decisions if decisions else None,
        "setup_ms": float(np.mean(setup)) if any(setup) else None,
        "run_s_mean": float(np.mean([r["wall_s"] for r in records])),
        "run_s_total": float(np.sum([r["wall_s"] for r in records])),
        "cpu_s_total": float(np.sum([r["cpu_s"] for r in records])),
        "mean_coverage": [round(float(x), 6) for x in curves.mean(axis=0)],
        "mean_free_coverage": [round(float(x), 6) for x in free_curves.mean(axis=0)],
        "per_trial": records,
    }


CSV_COLUMNS = ("table", "size", "steps", "robots", "algorithm", "trials", "cov_ave", "std", "suc_ave",
               "free_cov_ave", "steps95_median", "steps100_median", "reached100", "steps100_all_median",
               "steps100_all_mean", "reached100_all", "extended_steps", "paper_cov", "paper_std", "paper_suc",
               "decision_ms", "setup_ms")
_CSV_FORMATS = {"cov_ave": "{:.4f}", "std": "{:.6f}", "suc_ave": "{:.4f}", "free_cov_ave": "{:.4f}",
                "steps95_median": "{:g}", "steps100_median": "{:g}", "steps100_all_median": "{:g}",
                "steps100_all_mean": "{:.2f}", "setup_ms": "{:.2f}", "paper_cov": "{:.2f}", "paper_std": "{:.4f}",
                "paper_suc": "{:.2f}", "decision_ms": "{:.4f}"}


def _csv_value(key: str, value: Any) -> str:
    if value is None:
        return ""
    fmt = _CSV_FORMATS.get(key)
    return fmt.format(value) if fmt else str(value)


def write_csv(path: Path, summaries: Iterable[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for s in summaries:
            w.writerow([_csv_value(k, s[k]) for k in CSV_COLUMNS])


# --------------------------------------------------------------------------- text / markdown


def _triple(cov: float | None, std: float | None, suc: float | None) -> str:
    if cov is None:
        return DASH
    return f"{cov:.2f} / {std:.4f} / {suc:.2f}"


def _steps_text(median: float | None, reached: int, trials: int) -> str:
    m = DASH if median is None else f"{median:g}"
    return f"{m} ({reached}/{trials})"


def _ms_text(ms: float | None) -> str:
    return DASH if ms is None else f"{ms:.3f}"


def _delta_text(s: dict) -> str:
    return DASH if s["paper_cov"] is None else f"{s['cov_ave'] - s['paper_cov']:+.2f}"


TABLE_TITLES = {3: "Table III", 4: "Table IV"}


def table_heading(table: int, rows: Sequence[Row], trials: int) -> str:
    if table == 3:
        s = TABLE3_SETUP
        setting = f"{s['width']}x{s['height']}, {s['steps']} steps, {s['targets']} targets, N robots"
    else:
        s = TABLE4_SETUP
        setting = f"{s['robots']} robots, {s['targets']} targets, W x H map (W columns, H rows)"
    sizes = sorted({r.size for r in rows})
    maps = ", ".join(f"random:{z}:seed={MAP_SEED_BASE}..{MAP_SEED_BASE + trials - 1}" for z in sizes)
    return f"{TABLE_TITLES[table]}: {setting}; {trials} trials per row on {maps} (scenario seed = trial)"


_TEXT_HEADER = ("row", "steps", "algorithm", "ours Cov % / Std / Suc %", "paper Cov % / Std / Suc %", "dCov",
                "free %", "steps95 (n)", "steps100 (n)", "all100 med / mean (n)", "ms/dec")
#: The algorithms the side-by-side tables put next to each other (those that ran), the bound last.
SIDE_BY_SIDE = ("binswarm", "frontier", "proposed", "oracle")


def _all_text(s: dict) -> str:
    """Steps to 100 % of all cells: median / mean over the runs that got there (n of trials)."""
    if s["steps100_all_median"] is None:
        return f"{DASH} ({s['reached100_all']}/{s['trials']})"
    return f"{s['steps100_all_median']:g} / {s['steps100_all_mean']:.1f} ({s['reached100_all']}/{s['trials']})"


def _text_cells(s: dict) -> tuple[str, ...]:
    return (s["label"], str(s["steps"]), s["algorithm"], _triple(s["cov_ave"], s["std"], s["suc_ave"]),
            _triple(s["paper_cov"], s["paper_std"], s["paper_suc"]), _delta_text(s), f"{s['free_cov_ave']:.2f}",
            _steps_text(s["steps95_median"], s["reached95"], s["trials"]),
            _steps_text(s["steps100_median"], s["reached100"], s["trials"]), _all_text(s), _ms_text(s["decision_ms"]))


def _extend(summaries: Sequence[dict]) -> int:
    return next((s["extended_steps"] // s["steps"] for s in summaries if s.get("extended_steps")), EXTEND)


def naive_bound_of(row: Row) -> int:
    """Steps any planner needs at least to search every cell of the row's maps (see the oracle)."""
    from swarm.planners.oracle import naive_bound

    return naive_bound(row.width * row.height, row.robots)


def _grid_text(cells: list[tuple[str, ...] | None], right: set[int]) -> list[str]:
    """Aligned text columns: the header (cells[0]), a rule, then the rows; None is a blank line.
    Columns in ``right`` are right-aligned."""
    rows = [c for c in cells if c is not None]
    widths = [max(len(c[i]) for c in rows) for i in range(len(rows[0]))]

    def fmt(c: tuple[str, ...] | None) -> str:
        if c is None:
            return ""
        return "  ".join(x.rjust(widths[i]) if i in right else x.ljust(widths[i]) for i, x in enumerate(c)).rstrip()

    return [fmt(cells[0]), "  ".join("-" * w for w in widths)] + [fmt(c) for c in cells[1:]]


def format_table_text(table: int, rows: Sequence[Row], summaries: Sequence[dict], trials: int) -> str:
    ext = _extend(summaries)
    lines = [table_heading(table, rows, trials),
             "  Cov_ave % / Std (fraction, N-1) / Suc_ave % at the paper's step limit, ours beside the paper's; "
             "dCov = ours - paper; free % = free coverage of the reachable area;",
             f"  runs continue to {ext}x the limit: steps95/steps100 = median steps to 95 %/100 % free coverage, "
             "all100 = steps to 100 % of all cells (median / mean),",
             "  each over the runs reaching it (n of trials); ms/dec = mean decision time per robot per step"]
    cells: list[tuple[str, ...] | None] = [_TEXT_HEADER]
    for row in rows:
        group = [_text_cells(s) for s in summaries if s["row"] == row.row_id]
        if group:
            cells += ([None] if len(cells) > 1 else []) + group  # a blank line between rows
    lines += _grid_text(cells, {1, 5, 6, 10})
    side = format_side_by_side_text(table, rows, summaries)
    if side:
        lines += ["", side]
    return "\n".join(lines)


def _side_algorithms(summaries: Sequence[dict]) -> list[str]:
    ran = {s["algorithm"] for s in summaries}
    return [a for a in SIDE_BY_SIDE if a in ran]


def _find(summaries: Sequence[dict], row: Row, algorithm: str) -> dict | None:
    return next((s for s in summaries if s["row"] == row.row_id and s["algorithm"] == algorithm), None)


def format_side_by_side_text(table: int, rows: Sequence[Row], summaries: Sequence[dict]) -> str:
    """Cov % at the limit and median steps to 100 % of all cells, one column pair per algorithm of
    SIDE_BY_SIDE that ran, with the naive bound; empty when none of them ran."""
    algs = _side_algorithms(summaries)
    if not algs:
        return ""
    header = ("row", "steps", "naive bound") + tuple(f"{a} Cov % | all100" for a in algs)
    cells = [header]
    for row in rows:
        line = [row.label, str(row.steps), str(naive_bound_of(row))]
        for a in algs:
            s = _find(summaries, row, a)
            line.append(DASH if s is None else f"{s['cov_ave']:.2f} | "
                        + (DASH if s["steps100_all_median"] is None else f"{s['steps100_all_median']:g}")
                        + f" ({s['reached100_all']}/{s['trials']})")
        cells.append(tuple(line))
    title = (f"  side by side ({TABLE_TITLES[table]}): Cov % at the limit | median steps to 100 % of all cells "
             "(n reaching it); naive bound = ceil((cells - 9 N) / (5 N))")
    return "\n".join([title] + _grid_text(cells, set(range(1, len(header)))))


def format_tables_markdown(tables: Sequence[int], rows: Sequence[Row], summaries: Sequence[dict], trials: int,
                           command: str, wall: float, runs: int) -> str:
    ext = _extend(summaries)
    out = ["# Benchmark: the paper's Tables III and IV on generated maps", "",
           "Reproduce with:", "", "```", command, "```", "",
           f"{runs} runs in {wall:.1f} s wall ({platform.python_implementation()} {platform.python_version()}, "
           f"{os.cpu_count()} CPUs). The paper's obstacle maps are not published, so ours are seeded generated "
           "maps (`random:WxH:seed=S`): the paper's numbers are a reference, not an expected value. "
           "Every algorithm runs on the same instances (trial i: map seed "
           f"{MAP_SEED_BASE}+i, scenario seed i). Cov/Std/Suc as in the paper (Std is a fraction, N-1), at the "
           "paper's step limit; free = free coverage of the reachable area at the limit. Runs continue to "
           f"{ext}x the limit (and stop once every cell is searched): steps to 95 %/100 % of free coverage are "
           "medians over the runs that reach it (n/trials); steps to 100 % of all cells (obstacle cells count, "
           "searched when sensed from a neighbour) are median / mean over the runs that reach it (n/trials); "
           "ms = mean decision time per robot per step within the limit. `oracle` knows the map (the known-map "
           "bound: an achievable plan); the naive bound ceil((cells - 9 N) / (5 N)) assumes every window "
           "senses 9 new cells at the start and every move 5.", ""]
    for t in tables:
        trows = [r for r in rows if r.table == t]
        if not trows:
            continue
        out += [f"## {table_heading(t, trows, trials)}", "",
                "| row | steps | algorithm | Cov % | Std | Suc % | paper Cov % | paper Std | paper Suc % | "
                "free Cov % | steps to 95 % | steps to 100 % | steps to 100 % of all cells | ms/decision |",
                "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for row in trows:
            for s in summaries:
                if s["row"] != row.row_id:
                    continue
                has_paper = s["paper_cov"] is not None
                bold = "**" if s["algorithm"] == "proposed" else ""
                out.append("| " + " | ".join([
                    row.label, str(row.steps), f"{bold}{s['algorithm']}{bold}", f"{s['cov_ave']:.2f}",
                    f"{s['std']:.4f}", f"{s['suc_ave']:.2f}",
                    f"{s['paper_cov']:.2f}" if has_paper else DASH,
                    f"{s['paper_std']:.4f}" if has_paper else DASH,
                    f"{s['paper_suc']:.2f}" if has_paper else DASH,
                    f"{s['free_cov_ave']:.2f}",
                    _steps_text(s["steps95_median"], s["reached95"], s["trials"]),
                    _steps_text(s["steps100_median"], s["reached100"], s["trials"]),
                    _all_text(s),
                    _ms_text(s["decision_ms"])]) + " |")
        out.append("")
        algs = _side_algorithms([s for s in summaries if s["table"] == t])
        if algs:
            out += [f"### {TABLE_TITLES[t]} side by side: Cov % at the limit, median steps to 100 % of all cells", "",
                    "| row | steps | naive bound | " + " | ".join(f"{a} Cov % | {a} steps to 100 %" for a in algs)
                    + " |",
                    "|---|---:|---:|" + "---:|---:|" * len(algs)]
            for row in trows:
                line = [row.label, str(row.steps), str(naive_bound_of(row))]
                for a in algs:
                    s = _find(summaries, row, a)
                    if s is None:
                        line += [DASH, DASH]
                    else:
                        line += [f"{s['cov_ave']:.2f}", _steps_text(s["steps100_all_median"], s["reached100_all"],
                                                                    s["trials"])]
                out.append("| " + " | ".join(line) + " |")
            out.append("")
    return "\n".join(out)


# --------------------------------------------------------------------------- figures


def plot_fig7(path: Path, table: int, rows: Sequence[Row], summaries: Sequence[dict], algorithms: Sequence[str],
              trials: int) -> None:
    """Fig. 7-style mean coverage curves: one panel per algorithm, one curve per row (N or map size),
    the paper's final Cov_ave marked with a cross of the same colour where published."""
    from tools.plots import pyplot

    plt = pyplot()
    algs = [a for a in algorithms if any(s["algorithm"] == a for s in summaries)]
    if not algs:
        return
    ncols = min(3, len(algs))
    nrows = math.ceil(len(algs) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.6 * nrows), squeeze=False, sharex=True, sharey=True)
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(rows), 1)))
    for ax, alg in zip(axes.flat, algs):
        for colour, row in zip(colours, rows):
            s = next((x for x in summaries if x["row"] == row.row_id and x["algorithm"] == alg), None)
            if s is None:
                continue
            curve = 100.0 * np.asarray(s["mean_coverage"])
            label = f"{row.label}" + (f", {row.steps} steps" if table == 4 else "") + f": {s['cov_ave']:.1f} %"
            ax.plot(np.arange(len(curve)), curve, color=colour, lw=1.8, label=label)
            if s["paper_cov"] is not None:
                ax.plot([row.steps], [s["paper_cov"]], marker="x", ms=8, mew=2, color=colour, ls="none")
        ax.set_title(alg + (" (the paper's method)" if alg == "proposed" else ""))
        ax.grid(alpha=0.3)
        ax.set_ylim(0, 101)
        ax.legend(loc="best", fontsize=8)
    for ax in axes.flat[len(algs):]:
        ax.set_visible(False)
    for j in range(ncols):  # x labels on the lowest visible panel of each column
        visible = [i for i in range(nrows) if i * ncols + j < len(algs)]
        if visible:
            ax = axes[visible[-1], j]
            ax.xaxis.set_tick_params(labelbottom=True)
            ax.set_xlabel("step")
    for ax in axes[:, 0]:
        ax.set_ylabel("mean coverage %")
    what = "N robots, 20x20, 45 steps" if table == 3 else "4 robots, W x H maps"
    fig.suptitle(f"Fig. 7 ({TABLE_TITLES[table]}): average coverage vs step, {what}, {trials} trials per curve; "
                 "x = the paper's published Cov_ave", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- argument handling


def _int_list(text: str, option: str) -> list[int]:
    try:
        out = [int(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise BenchError(f"{option}: expected comma-separated whole numbers, got {text!r}") from None
    if not out:
        raise BenchError(f"{option}: empty list")
    return out


def _grid_list(text: str) -> list[tuple[int, int]]:
    out = []
    for part in text.replace(" ", "").split(","):
        if not part:
            continue
        bits = part.lower().split("x")
        try:
            w, h = int(bits[0]), int(bits[1])
            if len(bits) != 2 or w <= 0 or h <= 0:
                raise ValueError
        except (ValueError, IndexError):
            raise BenchError(f"--timing-grids: {part!r} is not WxH with positive sizes") from None
        out.append((w, h))
    if not out:
        raise BenchError("--timing-grids: empty list")
    return out


def resolve_algorithms(text: str | None, default: Sequence[str]) -> list[str]:
    from swarm.planners import ALGORITHMS

    if text is None:
        return list(default)
    names = [x for x in text.replace(" ", "").split(",") if x]
    if not names:
        raise BenchError("--algorithms: empty list")
    for n in names:
        if n not in ALGORITHMS:
            raise BenchError(f"--algorithms: unknown algorithm {n!r}: choose from {', '.join(ALGORITHMS)}")
    return list(dict.fromkeys(names))


def require_distributed(algorithms: Sequence[str], mode: str) -> None:
    """The real-swarm modes cannot run planners that read the ground truth (the oracle)."""
    from swarm.planners import planner_class

    for name in algorithms:
        if not planner_class(name).distributed:
            raise BenchError(f"{mode}: algorithm {name!r} reads the ground truth: it runs in `swarm sim` and the "
                             "tables only")


def check_loadable(algorithms: Sequence[str]) -> None:
    from swarm.planners import planner_class

    for name in algorithms:
        try:
            planner_class(name)
        except ImportError as e:
            raise AlgorithmUnavailable(f"algorithm {name!r} cannot be imported ({type(e).__name__}: {e}); "
                                       "choose others with --algorithms") from None


def planner_config(args: argparse.Namespace) -> PlannerConfig:
    from swarm.cli import UsageError, planner_config as cli_planner_config

    try:
        return cli_planner_config(args)
    except UsageError as e:
        raise BenchError(str(e)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `swarm bench` (called by swarm/cli.py on its `bench` sub-parser)."""
    g = parser.add_argument_group("tables (default mode)")
    g.add_argument("--tables", default="3,4", metavar="LIST", help="which of the paper's tables: 3, 4 or 3,4 (default)")
    g.add_argument("--rows", default=None, metavar="LIST",
                   help="only these rows: 3:N for Table III (e.g. 3:4), 4:WxH for Table IV (e.g. 4:40x20); comma-separated")
    g.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                   help=f"trials per row (default {DEFAULT_TRIALS}); trial i: map random:WxH:seed={MAP_SEED_BASE}+i, seed i")
    g.add_argument("--algorithms", default=None, metavar="LIST",
                   help="comma-separated algorithms (default: all registered for the tables, proposed for --timing)")
    g.add_argument("--jobs", type=int, default=None, metavar="N", help="worker processes (default: os.cpu_count())")
    g.add_argument("--extend", type=int, default=EXTEND, metavar="X",
                   help=f"runs go on to X times the paper's step limit for the steps-to columns (default {EXTEND}; "
                        "Cov/Std/Suc are read at the limit)")
    g.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="K",
                   help=f"trials per pool task (default {DEFAULT_CHUNK})")
    g.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default {DEFAULT_OUT})")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--no-plots", action="store_true", help="skip the Fig. 7 PNGs")
    from swarm.cli import add_algorithm_arguments

    add_algorithm_arguments(parser)
    t = parser.add_argument_group("timing (--timing)")
    t.add_argument("--timing", action="store_true", help="measure decision time per robot and per swarm step instead")
    t.add_argument("--timing-grids", default=DEFAULT_TIMING_GRIDS, metavar="LIST",
                   help=f"WxH grids (default {DEFAULT_TIMING_GRIDS})")
    t.add_argument("--timing-robots", default=DEFAULT_TIMING_ROBOTS, metavar="LIST",
                   help=f"robot counts (default {DEFAULT_TIMING_ROBOTS}; combos covering > half the map are skipped)")
    t.add_argument("--timing-steps", type=int, default=DEFAULT_TIMING_STEPS, metavar="K",
                   help=f"steps per timing run (default {DEFAULT_TIMING_STEPS})")
    i = parser.add_argument_group("information (--sight)")
    i.add_argument("--sight", default=None, metavar="LIST",
                   help="instead of the tables: binswarm's steps to 100 %% when it also knows the true obstacles "
                        "up to R cells beyond what its robots sensed, for each R of LIST (0, 1, 2, ... or 'all': "
                        "the whole map), against the oracle; on the rows of --tables/--rows, --trials instances "
                        "each (e.g. --sight 0,1,2,all --rows 4:40x40)")
    w = parser.add_argument_group("real swarm (--swarm)")
    w.add_argument("--swarm", action="store_true",
                   help="per-step latency of the real Zenoh swarm (sense, exchange, decision chain, move) beside "
                        "the in-process step, and start-up time")
    w.add_argument("--swarm-robots", default="2,4,8,16,32", metavar="LIST", help="swarm sizes (default 2,4,8,16,32)")
    w.add_argument("--swarm-steps", type=int, default=30, metavar="K", help="steps per swarm run (default 30)")
    w.add_argument("--swarm-map", default="random:40x40:seed=1", metavar="MAP", help="map (default random:40x40:seed=1)")
    w.add_argument("--faults", nargs="?", const="default", default=None, metavar="LIST",
                   help="instead: run each fault (comma-separated specs; default: one of each kind) in a real swarm "
                        "on --swarm-map with 4 robots for --fault-steps steps, against a clean run")
    w.add_argument("--fault-steps", type=int, default=250, metavar="K", help="steps of each fault run (default 250)")
    w.add_argument("--swarm-record", action="store_true",
                   help="also run every size with the recorder on and report the recording's cost")


def _defaults() -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args([])


def _complete(args: argparse.Namespace) -> argparse.Namespace:
    """Fill options missing from a hand-made Namespace with their defaults."""
    full = vars(_defaults())
    full.update({k: v for k, v in vars(args).items()})
    return argparse.Namespace(**full)


def _jsonable_args(args: argparse.Namespace) -> dict:
    return {k: v for k, v in vars(args).items() if isinstance(v, (str, int, float, bool, type(None), list))}


def command_line(args: argparse.Namespace, timing: bool = False) -> str:
    """An equivalent `swarm bench` command with every effective option spelled out."""
    parts = ["swarm", "bench"]
    if timing:
        parts += ["--timing", "--algorithms", args.algorithms_resolved, "--timing-grids", args.timing_grids,
                  "--timing-robots", args.timing_robots, "--timing-steps", str(args.timing_steps)]
    else:
        parts += ["--tables", args.tables]
        if args.rows:
            parts += ["--rows", args.rows]
        parts += ["--trials", str(args.trials), "--algorithms", args.algorithms_resolved,
                  "--jobs", str(args.jobs_resolved), "--chunk", str(args.chunk), "--extend", str(args.extend)]
    from swarm.cli import algorithm_argv

    parts += algorithm_argv(args)
    parts += ["--out", str(args.out)]
    if args.no_plots and not timing:
        parts.append("--no-plots")
    return " ".join(parts)


# --------------------------------------------------------------------------- the tables


def _progress(total: int, quiet: bool):
    from tqdm import tqdm

    return tqdm(total=total, file=sys.stderr, unit="run", dynamic_ncols=True, leave=False,
                disable=quiet or not sys.stderr.isatty())


def run_tasks(fn: Callable[..., Any], tasks: Sequence[tuple[Any, tuple]], jobs: int) -> Iterator[tuple[Any, Any]]:
    """(key, ``fn(*args)``) for every (key, args) task, as they finish: in this process with one
    job (same results, no spawn overhead, easy to profile), else in a spawn-context process pool
    (``fn`` must pickle: a module-level function); an error cancels the tasks not yet started."""
    if jobs == 1:
        for key, fn_args in tasks:
            yield key, fn(*fn_args)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(fn, *fn_args): key for key, fn_args in tasks}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def resolve_jobs(args: argparse.Namespace) -> int:
    """``--jobs``, default: every CPU."""
    jobs = (os.cpu_count() or 1) if args.jobs is None else args.jobs
    if jobs <= 0:
        raise BenchError(f"--jobs must be >= 1, got {jobs}")
    return jobs


def resolve_rows(args: argparse.Namespace) -> tuple[list[int], list[Row]]:
    """(the tables, their rows) that ``--tables`` and ``--rows`` select."""
    tables = sorted(set(_int_list(args.tables, "--tables")))
    for t in tables:
        table_rows(t)  # validates
    rows_filter = [x for x in args.rows.replace(" ", "").split(",") if x] if args.rows else None
    return tables, select_rows(tables, rows_filter)


def run_tables(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    from swarm.planners import ALGORITHMS

    if args.trials <= 0:
        raise BenchError(f"--trials must be >= 1, got {args.trials}")
    if args.chunk <= 0:
        raise BenchError(f"--chunk must be >= 1, got {args.chunk}")
    if args.extend < 1:
        raise BenchError(f"--extend must be >= 1, got {args.extend}")
    jobs = resolve_jobs(args)
    tables, rows = resolve_rows(args)
    algorithms = resolve_algorithms(args.algorithms, ALGORITHMS)
    config = planner_config(args)
    check_loadable(algorithms)
    args.algorithms_resolved = ",".join(algorithms)
    args.jobs_resolved = jobs

    tasks = []
    for row, twins in twin_groups(rows):
        for alg in algorithms:
            for lo in range(0, args.trials, args.chunk):
                tasks.append((row, alg, list(range(lo, min(lo + args.chunk, args.trials))), twins))
    tasks.sort(key=lambda t: -t[0].cost() * len(t[2]))  # biggest first: better load balance
    total_runs = len(rows) * len(algorithms) * args.trials
    simulated_runs = sum(len(t[2]) for t in tasks)
    collected: dict[tuple[str, str], dict] = {}

    def collect(res: dict) -> None:
        parts = [(res["row"].row_id, res)] + list(res["twins"].items())
        for rid, part in parts:
            slot = collected.setdefault((rid, res["algorithm"]), {"records": [], "metrics": []})
            slot["records"].extend(part["records"])
            slot["metrics"].extend(part["metrics"])

    bar = _progress(total_runs, args.quiet)
    try:
        work = [(len(trials) * (1 + len(twins)), (row, alg, trials, config, args.extend, twins))
                for row, alg, trials, twins in tasks]
        for runs, res in run_tasks(run_batch, work, jobs):
            collect(res)
            bar.update(runs)
    finally:
        bar.close()

    summaries = [summarise(row, alg, collected[(row.row_id, alg)]["records"], collected[(row.row_id, alg)]["metrics"])
                 for row in rows for alg in algorithms]
    warnings = [w for s in summaries for r in s["per_trial"] for w in r["warnings"]]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = command_line(args)
    written = []
    for t in tables:
        trows = [r for r in rows if r.table == t]
        tsum = [s for s in summaries if s["table"] == t]
        if not trows:
            continue
        print(format_table_text(t, trows, tsum, args.trials))
        print()
        csv_path = out / f"table{t}.csv"
        write_csv(csv_path, tsum)
        written.append(csv_path)
        if not args.no_plots:
            png = out / f"fig7_table{t}.png"
            plot_fig7(png, t, trows, tsum, algorithms, args.trials)
            written.append(png)
    cpu = {alg: sum(s["cpu_s_total"] for s in summaries if s["algorithm"] == alg) for alg in algorithms}
    cpu_total = sum(cpu.values()) or 1.0
    print("simulation CPU time by algorithm (summed over workers): " + ", ".join(
        f"{a} {cpu[a]:.1f} s ({100 * cpu[a] / cpu_total:.0f} %)" for a in sorted(cpu, key=cpu.get, reverse=True)))
    for w in warnings[:10]:
        print(f"warning: {w}", file=sys.stderr)
    wall = time.perf_counter() - started
    md_path = out / "tables.md"
    md_path.write_text(format_tables_markdown(tables, rows, summaries, args.trials, command, wall, total_runs))
    written.append(md_path)
    doc = {
        "format": FORMAT,
        "command": command,
        "argv": list(sys.argv),
        "args": _jsonable_args(args),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "platform": {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
                     "system": platform.system()},
        "config": dataclasses.asdict(config),
        "map_seed_base": MAP_SEED_BASE,
        "instances": "trial i of a row: map random:WxH:seed={map_seed_base + i}, scenario seed i; "
                     "the same instances for every algorithm",
        "tables": tables,
        "rows": [dataclasses.asdict(r) | {"row": r.row_id, "label": r.label} for r in rows],
        "algorithms": algorithms,
        "paper_algorithms": list(PAPER_ALGORITHMS),
        "trials": args.trials,
        "jobs": jobs,
        "runs": total_runs,
        "simulated_runs": simulated_runs,
        "wall_s": wall,
        "cpu_s_by_algorithm": cpu,
        "warnings": warnings,
        "results": summaries,
    }
    json_path = out / "bench.json"
    json_path.write_text(json.dumps(doc) + "\n")
    written.append(json_path)
    print("wrote " + ", ".join(str(p) for p in written))
    wall = time.perf_counter() - started
    shared = "" if simulated_runs == total_runs else f", {simulated_runs} simulated (rows sharing maps share runs)"
    print(f"bench: {total_runs} runs ({len(rows)} rows x {len(algorithms)} algorithms x {args.trials} trials{shared}, "
          f"runs continued to {args.extend}x the step limit) in {wall:.1f} s wall "
          f"with {jobs} job{'s' if jobs != 1 else ''}")
    return 0


# --------------------------------------------------------------------------- timing


def timed_run(scenario, algorithm: str, config: PlannerConfig | None = None, planner: TimedPlanner | None = None,
              stop_covered_after: int | None = None) -> dict:
    """Run ``scenario`` as :func:`swarm.sim.simulate` does, timing each part (seconds).

    Returns per-decision times, per-step times (decision chain + sharing + BIN update; world
    sensing and arbitration excluded), the BIN update share of each step, the time the planner
    spent on the ground truth before the run (``setup_s``, planners that ask for it only), and the
    coverage curve and paths (identical to simulate's).

    ``stop_covered_after``: stop early once every cell of the map is searched and at least that
    many steps are done. Nothing after that point can change a metric -- coverage stays at 1 --
    so the returned curve and paths are simulate's cut at that step.
    """
    from swarm.core.belief import Belief
    from swarm.core.geometry import heading_of
    from swarm.planners import make_planner
    from swarm.sim import RobotState, bind_ground_truth, decide_step, share
    from world.model import World

    config = config or PlannerConfig()
    planner = planner or TimedPlanner(make_planner(algorithm, config))
    t_setup = time.perf_counter()
    bind_ground_truth(planner, scenario)
    setup_s = time.perf_counter() - t_setup if getattr(planner, "bind_ground_truth", None) is not None else 0.0
    grid = scenario.grid
    world = World(grid.obstacles, scenario.targets, scenario.starts)
    n = len(scenario.starts)
    shared = Belief.empty(grid.obstacles.shape, config.bin)
    robots = [RobotState(i, shared) for i in range(n)]
    share(robots, world.sense_all(0))
    coverage = [world.coverage()]
    paths = [[(int(r), int(c))] for r, c in scenario.starts]
    step_s, chain_s, share_s = [], [], []
    clock = time.perf_counter
    for step in range(scenario.steps):
        if stop_covered_after is not None and step >= stop_covered_after and coverage[-1] >= 1.0:
            break
        positions = world.positions.copy()
        t0 = clock()
        token, proposed = decide_step(planner, robots, positions, step, scenario.seed, budget=scenario.steps)
        t1 = clock()
        arb = world.arbitrate(proposed)
        for i in range(n):
            d = heading_of(arb.positions[i] - positions[i])
            if d is not None:
                robots[i].heading = d
            paths[i].append((int(arb.positions[i][0]), int(arb.positions[i][1])))
        obs = world.sense_all(step + 1)
        t2 = clock()
        share(robots, obs)
        t3 = clock()
        coverage.append(world.coverage())
        chain_s.append(t1 - t0)
        share_s.append(t3 - t2)
        step_s.append((t1 - t0) + (t3 - t2))
    return {"decision_s": planner.times, "step_s": step_s, "chain_s": chain_s, "share_s": share_s,
            "coverage": coverage, "paths": paths, "setup_s": setup_s}


def _ms_stats(seconds: Sequence[float]) -> dict:
    a = 1e3 * np.asarray(seconds, dtype=float)
    if a.size == 0:
        return {"median": None, "p95": None, "mean": None, "n": 0}
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "mean": float(a.mean()), "n": int(a.size)}


def timing_combos(grids: Sequence[tuple[int, int]], robot_counts: Sequence[int]) -> tuple[list, list]:
    """(kept, skipped) (W, H, N) combos; skipped when N 3x3 windows exceed half the map's cells."""
    kept, skipped = [], []
    for w, h in grids:
        for n in robot_counts:
            (kept if 9 * n <= w * h / 2 else skipped).append((w, h, n))
    return kept, skipped


TIMING_CSV_COLUMNS = ("algorithm", "grid", "width", "height", "robots", "steps", "decisions", "robot_median_ms",
                      "robot_p95_ms", "robot_mean_ms", "step_median_ms", "step_p95_ms", "step_mean_ms",
                      "bin_update_median_ms", "paper_robot_ms", "paper_over_ours")


def run_timing(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    from world.scenario import build_scenario

    algorithms = resolve_algorithms(args.algorithms, ("proposed",))
    if args.timing_steps <= 0:
        raise BenchError(f"--timing-steps must be >= 1, got {args.timing_steps}")
    grids = _grid_list(args.timing_grids)
    robot_counts = _int_list(args.timing_robots, "--timing-robots")
    if min(robot_counts) <= 0:
        raise BenchError(f"--timing-robots must all be >= 1, got {args.timing_robots}")
    config = planner_config(args)
    check_loadable(algorithms)
    args.algorithms_resolved = ",".join(algorithms)
    combos, skipped = timing_combos(grids, robot_counts)
    if not combos:
        raise BenchError("--timing-grids/--timing-robots leave no combination (robots' windows cover > half the map)")

    # warm-up (imports, cached sequence tables, first-call allocations), untimed
    warm = build_scenario("random:20x20:seed=1000", robots=2, steps=3, seed=0, grid=_grid("random:20x20:seed=1000"))
    for alg in algorithms:
        timed_run(warm, alg, config)

    rows = []
    bar = _progress(len(combos) * len(algorithms), args.quiet)
    try:
        for alg in algorithms:
            for w, h, n in combos:
                spec = f"random:{w}x{h}:seed={MAP_SEED_BASE}"
                scen = build_scenario(spec, robots=n, steps=args.timing_steps, seed=0, grid=_grid(spec))
                t = timed_run(scen, alg, config)
                robot, step, upd = _ms_stats(t["decision_s"]), _ms_stats(t["step_s"]), _ms_stats(t["share_s"])
                rows.append({"algorithm": alg, "grid": f"{w}x{h}", "width": w, "height": h, "robots": n,
                             "steps": args.timing_steps, "map": spec, "seed": 0, "decisions": robot["n"],
                             "robot_median_ms": robot["median"], "robot_p95_ms": robot["p95"],
                             "robot_mean_ms": robot["mean"], "step_median_ms": step["median"],
                             "step_p95_ms": step["p95"], "step_mean_ms": step["mean"],
                             "bin_update_median_ms": upd["median"], "paper_robot_ms": PAPER_DECISION_MS,
                             "paper_over_ours": PAPER_DECISION_MS / robot["median"] if robot["median"] else None})
                bar.update(1)
    finally:
        bar.close()

    header = ("algorithm", "grid", "robots", "robot med ms", "robot p95 ms", "step med ms", "step p95 ms",
              "BIN upd med ms", "paper/ours")
    cells = [header] + [(r["algorithm"], r["grid"], str(r["robots"]), f"{r['robot_median_ms']:.3f}",
                         f"{r['robot_p95_ms']:.3f}", f"{r['step_median_ms']:.3f}", f"{r['step_p95_ms']:.3f}",
                         f"{r['bin_update_median_ms']:.3f}",
                         f"{r['paper_over_ours']:.1f}x" if r["paper_over_ours"] else DASH) for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(header))]
    print(f"Decision timing: {args.timing_steps} steps per run, one run per combination (map "
          f"random:WxH:seed={MAP_SEED_BASE}, seed 0), time.perf_counter in this process, L = {config.dmpc.horizon}")
    print("  robot = one planner decision (proposed: incl. the VBIN update handed on); step = the whole decision "
          "chain + sharing + BIN update (world sensing/arbitration excluded)")
    for i, c in enumerate(cells):
        print("  ".join(x.ljust(widths[j]) if j < 2 else x.rjust(widths[j]) for j, x in enumerate(c)))
        if i == 0:
            print("  ".join("-" * wd for wd in widths))
    if skipped:
        print("skipped (robots' windows would cover more than half the map): "
              + ", ".join(f"{w}x{h}/{n}" for w, h, n in skipped))
    print(f"paper: {PAPER_DECISION_MS} ms per robot decision (MATLAB, 2.9 GHz); paper/ours = that over our median")
    ref = next((r for r in rows if r["algorithm"] == "proposed" and r["grid"] == "40x40" and r["robots"] == 4), None)
    if ref is not None and config.dmpc.horizon == 3:
        ok_r = "ok" if ref["robot_median_ms"] <= TIMING_TARGET_ROBOT_MS else "ABOVE TARGET"
        ok_s = "ok" if ref["step_median_ms"] <= TIMING_TARGET_STEP_MS else "ABOVE TARGET"
        print(f"target proposed L=3 40x40: per robot decision {ref['robot_median_ms']:.3f} ms "
              f"(<= {TIMING_TARGET_ROBOT_MS} ms: {ok_r}); 4-robot swarm step {ref['step_median_ms']:.3f} ms "
              f"(<= {TIMING_TARGET_STEP_MS} ms: {ok_s}); {PAPER_DECISION_MS / ref['robot_median_ms']:.0f}x "
              "faster per decision than the paper's")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "timing.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(TIMING_CSV_COLUMNS)
        for r in rows:
            wr.writerow(["" if r[k] is None else (f"{r[k]:.5f}" if isinstance(r[k], float) else r[k])
                         for k in TIMING_CSV_COLUMNS])
    wall = time.perf_counter() - started
    doc = {"format": TIMING_FORMAT, "command": command_line(args, timing=True), "argv": list(sys.argv),
           "args": _jsonable_args(args), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
           "platform": {"python": platform.python_version(), "machine": platform.machine(),
                        "processor": platform.processor(), "cpus": os.cpu_count()},
           "config": dataclasses.asdict(config), "paper_robot_ms": PAPER_DECISION_MS,
           "targets": {"robot_ms": TIMING_TARGET_ROBOT_MS, "step_ms": TIMING_TARGET_STEP_MS,
                       "setting": "proposed, L=3, 40x40, 4 robots"},
           "skipped": [{"grid": f"{w}x{h}", "robots": n} for w, h, n in skipped], "wall_s": wall, "results": rows}
    (out / "timing.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out / 'timing.csv'}, {out / 'timing.json'}")
    print(f"timing: {len(rows)} runs in {wall:.1f} s wall")
    return 0


# --------------------------------------------------------------------------- the real swarm


def run_swarm(args: argparse.Namespace) -> int:
    from swarm.cli import algorithm_argv
    from tools.bench.swarm import HEADER, run_swarm_bench

    sizes = _int_list(args.swarm_robots, "--swarm-robots")
    if any(n < 1 for n in sizes) or args.swarm_steps < 1:
        raise BenchError("--swarm-robots must be >= 1 and --swarm-steps >= 1")
    algorithms = resolve_algorithms(args.algorithms, ["proposed"])
    require_distributed(algorithms, "--swarm")
    config = planner_config(args)
    t0 = time.perf_counter()
    for algorithm in algorithms:
        print(f"Real swarm, {algorithm}, {args.swarm_map}, {args.swarm_steps} steps; ms median/p95 per step "
              "(slowest robot per phase); in-process = `swarm sim` step on the same scenario")
        print(HEADER)
        run_swarm_bench(tuple(sizes), args.swarm_steps, algorithm, Path(args.out) / algorithm,
                        map_spec=args.swarm_map, params=algorithm_argv(args), config=config,
                        record=args.swarm_record)
    print(f"wrote {Path(args.out)}/<algorithm>/swarm.csv, swarm.json; {time.perf_counter() - t0:.1f} s")
    return 0


def run_faults(args: argparse.Namespace) -> int:
    from swarm.cli import algorithm_argv
    from swarm.net.faults import FaultSpecError, parse_fault
    from swarm.planners import planner_class
    from tools.bench.faults import DEFAULT_FAULTS, HEADER, run_fault_bench

    specs = DEFAULT_FAULTS if args.faults == "default" else tuple(x for x in args.faults.split(",") if x)
    try:
        for spec in specs:
            parse_fault(spec, 4)
    except FaultSpecError as e:
        raise BenchError(str(e)) from None
    if args.fault_steps < 1:
        raise BenchError("--fault-steps must be >= 1")
    algorithm = resolve_algorithms(args.algorithms, ["proposed"])[0]
    require_distributed([algorithm], "--faults")
    config = planner_config(args)
    deadline = planner_class(algorithm).step_deadline_s  # the swarm's default for this planner
    print(f"Faults in a real swarm: {algorithm}, 4 robots, {args.swarm_map}, {args.fault_steps} steps, "
          f"deadline {deadline:g} s; "
          "each run against the clean one")
    print(HEADER)
    run_fault_bench(specs, args.swarm_map, 4, args.fault_steps, algorithm, Path(args.out) / "faults",
                    algorithm_argv(args), config)
    print(f"wrote {Path(args.out) / 'faults'}/faults.csv, faults.json and the recordings")
    return 0


def run_sight(args: argparse.Namespace) -> int:
    from tools.bench.sight import ALL, ORACLE, SIGHT_ALGORITHM, parse_sight, run_sight_bench

    try:
        sights = parse_sight(args.sight)
    except ValueError as e:
        raise BenchError(str(e)) from None
    if args.trials <= 0 or args.extend < 1:
        raise BenchError(f"--trials must be >= 1 and --extend >= 1, got {args.trials} and {args.extend}")
    jobs = resolve_jobs(args)
    rows = [row for row, _ in twin_groups(resolve_rows(args)[1])]  # twins share their instances
    check_loadable([SIGHT_ALGORITHM, ORACLE])
    config = planner_config(args)
    from swarm.cli import algorithm_argv

    command = " ".join(["swarm", "bench", "--sight", ",".join("all" if s is ALL else str(s) for s in sights),
                        "--tables", args.tables, *(["--rows", args.rows] if args.rows else []),
                        "--trials", str(args.trials), "--extend", str(args.extend), "--jobs", str(jobs),
                        *algorithm_argv(args), "--out", str(args.out), *(["--no-plots"] if args.no_plots else [])])
    run_sight_bench(rows, sights, args.trials, config, args.extend, jobs, Path(args.out) / "sight", args.quiet, command,
                    plots=not args.no_plots)
    return 0


# --------------------------------------------------------------------------- entry points


def run(args: argparse.Namespace) -> int:
    """`swarm bench`: returns 0, 2 on bad input (one line on stderr), 1 if an algorithm is unavailable."""
    args = _complete(args)
    try:
        if getattr(args, "faults", None):
            return run_faults(args)
        if getattr(args, "swarm", False):
            return run_swarm(args)
        if getattr(args, "sight", None):
            return run_sight(args)
        return run_timing(args) if args.timing else run_tables(args)
    except BenchError as e:
        print(f"swarm bench: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except AlgorithmUnavailable as e:
        print(f"swarm bench: error: {e}", file=sys.stderr)
        return EXIT_FAILURE


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.bench.tables", description=__doc__.split("\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    # Re-enter through the package so pool tasks pickle as tools.bench.*, not __main__.*.
    from tools.bench.tables import main as _main

    sys.exit(_main())
