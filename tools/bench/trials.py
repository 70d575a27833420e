"""The bench's trials: one seeded trial of a row, run and timed, and the pool that runs many.

Trial ``i`` of a row (tools/bench/rows.py) runs on the generated map ``random:WxH:seed={1000+i}``
with scenario seed ``i`` (starts and targets are drawn from that seed by
:func:`world.scenario.build_scenario`), so every algorithm sees exactly the same instances. Each
run is :func:`swarm.sim.simulate`'s with a :class:`Stopwatch` observing it: the bench times the
decisions and BIN updates, the simulator keeps no clocks. The tables and ``--sight`` run their
trials here; ``--timing`` reuses the stopwatch.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from functools import lru_cache
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from tqdm import tqdm

from swarm.core.metrics import free_coverage_curve, run_metrics, steps_to
from swarm.planners import Planner, PlannerConfig, make_planner, planner_class
from swarm.sim import DECISIONS, SETUP, TURN, UPDATE, Observer, simulate
from tools.bench.options import EXTEND
from tools.bench.rows import Row
from world.maps import load_map, reachable_mask
from world.scenario import build_scenario

# --------------------------------------------------------------------------- one timed run


class Stopwatch(Observer):
    """Times the parts of :func:`swarm.sim.simulate`'s steps with ``time.perf_counter`` (seconds).

    ``seconds[part]`` holds one entry per occurrence, in order: per robot turn (TURN), per step's
    decision chain (DECISIONS), per BIN update (UPDATE, the first sensing included) and the setup.
    ``stop_covered_after``: end the run once every cell is searched and at least that many steps
    are done (nothing after that point can change a metric: coverage stays at 1).
    """

    def __init__(self, stop_covered_after: int | None = None) -> None:
        self.stop_covered_after = stop_covered_after
        self.seconds: dict[str, list[float]] = {SETUP: [], DECISIONS: [], TURN: [], UPDATE: []}
        self._started: dict[str, float] = {}

    def start(self, part: str, step: int, robot: int | None = None) -> None:
        self._started[part] = time.perf_counter()

    def end(self, part: str, step: int, robot: int | None = None) -> None:
        self.seconds[part].append(time.perf_counter() - self._started[part])

    def stop(self, steps: int, coverage: float) -> bool:
        return self.stop_covered_after is not None and steps >= self.stop_covered_after and coverage >= 1.0


def timed_run(scenario, algorithm: str, config: PlannerConfig | None = None, planner: Planner | None = None,
              stop_covered_after: int | None = None) -> dict:
    """:func:`swarm.sim.simulate` of ``scenario`` with a :class:`Stopwatch` (times in seconds).

    Returns per-robot decision times (each robot's turn), per-step times (decision chain + sharing
    + BIN update; world sensing and arbitration excluded) with their two parts, the time the
    planner spent on the ground truth before the run (``setup_s``, planners that read it only),
    the planner, simulate's coverage curve and paths (cut where ``stop_covered_after`` ends it), and
    each step's critical path in robots (``hops``: the single chain's is every robot).
    """
    config = config or PlannerConfig()
    planner = planner or make_planner(algorithm, config)
    watch = Stopwatch(stop_covered_after)
    out = simulate(scenario, algorithm, config, planner=planner, observer=watch)
    result = out.result
    chain, share = watch.seconds[DECISIONS], watch.seconds[UPDATE][1:]  # the first sensing precedes step 0
    setup = watch.seconds[SETUP][0] if getattr(planner, "reads_ground_truth", False) else 0.0
    return {"decision_s": watch.seconds[TURN], "step_s": [c + s for c, s in zip(chain, share)], "chain_s": chain,
            "share_s": share, "coverage": result.coverage, "paths": result.paths, "setup_s": setup,
            "planner": planner, "hops": [r.hops for r in out.records]}


# --------------------------------------------------------------------------- one trial (worker)


@lru_cache(maxsize=512)
def grid_of(spec: str):
    """The map of ``spec``, loaded once per process."""
    return load_map(spec)


def reads_budget(algorithm: str) -> bool:
    """Whether a planner's decisions depend on the step budget (``Planner.reads_budget``: the
    known-map ``oracle`` and ``binswarm``); every other planner decides the same whatever the budget."""
    return planner_class(algorithm).reads_budget


def jsonable(value: Any) -> Any:
    """``value`` if JSON can write it, else None."""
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
    from these paths and its own targets: one simulation serves both rows. ``make``: a planner
    built another way (``--sight``).
    """
    config = config or PlannerConfig()
    make = make or (lambda: make_planner(algorithm, config))
    spec = row.map_spec(trial)
    grid = grid_of(spec)
    limit = row.steps

    def scenario_with(steps: int):
        return build_scenario(spec, robots=row.robots, steps=steps, seed=trial, targets=row.targets, grid=grid)

    scenario = scenario_with(extend * limit)
    started, cpu_started = time.perf_counter(), time.process_time()
    if reads_budget(algorithm):
        at_limit = timed_run(scenario_with(limit), algorithm, config, make())
        runs = [at_limit]
        if at_limit["coverage"][-1] >= 1.0:
            long = at_limit
        else:
            long = timed_run(scenario, algorithm, config, make(), stop_covered_after=limit)
            runs.append(long)
    else:
        at_limit = long = timed_run(scenario, algorithm, config, make(), stop_covered_after=limit)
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
    m = dataclasses.replace(m, steps_to_95=steps_to(long_free, 0.95), steps_to_99=steps_to(long_free, 0.99),
                            steps_to_100=steps_to(long_free, 1.0))
    warnings = []
    if abs(m.cov - coverage[-1]) > 1e-9:
        warnings.append(f"{algorithm} {row.row_id} trial {trial}: coverage from paths {m.cov:.6f} "
                        f"!= simulator's {coverage[-1]:.6f}")
    times = at_limit["decision_s"][: row.robots * limit]  # decisions within the paper's limit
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
        "planner_info": jsonable(getattr(at_limit["planner"], "info", None)),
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
        tm = dataclasses.replace(tm, steps_to_95=m.steps_to_95, steps_to_99=m.steps_to_99,
                                 steps_to_100=m.steps_to_100)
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


# --------------------------------------------------------------------------- the pool


def progress(total: int, quiet: bool):
    """A progress bar on stderr (none with ``quiet`` or when stderr is no terminal)."""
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
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(fn, *fn_args): key for key, fn_args in tasks}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
