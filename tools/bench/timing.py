"""`swarm bench --timing`: the decision time per robot and per swarm step, in this process.

For each grid x robot count (combos where the robots' windows would cover more than half the
map are skipped) one seeded scenario runs ``--timing-steps`` steps of :func:`swarm.sim.simulate`
in *this* process (no pool, so nothing competes for the CPU), watched by the bench's
:class:`tools.bench.trials.Stopwatch`:

* per robot decision: one robot's turn, i.e. the legal moves and its planner's decision (for
  ``proposed`` this includes planning on the VBIN and the VBIN update handed to the next robot:
  the whole grid's integration by default, a patch around the robot with
  ``--set proposed.vbin=local``; the first robot's turn also carries ``begin_step``, the VBIN
  copy). Nothing in a turn passes over all the robots in Python, so it does not grow with their
  number; a step grows linearly, plus the decision order's nearest-neighbour chain (O(N^2) by
  definition, vectorised);
* per swarm step: the whole decision chain (order and every robot's turn) plus sharing the
  observations and the BIN update, i.e. one full lockstep step except the world's own work
  (sensing and move arbitration).

The paper's time per robot decision (MATLAB, 2.9 GHz, tools/paper.py) is printed beside ours.
Benchmarks are not tests: nothing here asserts timings.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from tools.bench.options import (BenchError, check_loadable, grid_list, int_list, jsonable_args,
                                 require_local_chains, resolve_algorithms, typed_command)
from tools.commands import planner_config
from tools.bench.rows import MAP_SEED_BASE
from tools.bench.trials import grid_of, progress, timed_run
from tools.paper import PAPER_DECISION_MS
from world.scenario import build_scenario

TIMING_FORMAT = "binswarm.timing/1"
TIMING_TARGET_ROBOT_MS = 0.35  # proposed, L = 3, 40x40, per robot decision
TIMING_TARGET_STEP_MS = 2.0  # proposed, L = 3, 40x40, per 4-robot swarm step incl. the BIN update
DASH = "—"


def ms_stats(seconds: Sequence[float]) -> dict:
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
                      "bin_update_median_ms", "paper_robot_ms", "paper_over_ours", "chains", "hops_median")


def run(args: argparse.Namespace) -> int:
    """Time ``--algorithms`` (default proposed) on every grid x robot count; print and write the table."""
    started = time.perf_counter()
    algorithms = resolve_algorithms(args.algorithms, ("proposed",))
    if args.timing_steps <= 0:
        raise BenchError(f"--timing-steps must be >= 1, got {args.timing_steps}")
    grids = grid_list(args.timing_grids, "--timing-grids")
    robot_counts = int_list(args.timing_robots, "--timing-robots")
    if min(robot_counts) <= 0:
        raise BenchError(f"--timing-robots must all be >= 1, got {args.timing_robots}")
    config = planner_config(args)
    check_loadable(algorithms)
    require_local_chains(algorithms, config)
    local = config.chains != "single"
    combos, skipped = timing_combos(grids, robot_counts)
    if not combos:
        raise BenchError("--timing-grids/--timing-robots leave no combination (robots' windows cover > half the map)")

    # warm-up (imports, cached sequence tables, first-call allocations), untimed
    warm = build_scenario("random:20x20:seed=1000", robots=2, steps=3, seed=0, grid=grid_of("random:20x20:seed=1000"))
    for alg in algorithms:
        timed_run(warm, alg, config)

    rows = []
    bar = progress(len(combos) * len(algorithms), args.quiet)
    try:
        for alg in algorithms:
            for w, h, n in combos:
                spec = f"random:{w}x{h}:seed={MAP_SEED_BASE}"
                scen = build_scenario(spec, robots=n, steps=args.timing_steps, seed=0, grid=grid_of(spec))
                t = timed_run(scen, alg, config)
                robot, step, upd = ms_stats(t["decision_s"]), ms_stats(t["step_s"]), ms_stats(t["share_s"])
                rows.append({"algorithm": alg, "grid": f"{w}x{h}", "width": w, "height": h, "robots": n,
                             "steps": args.timing_steps, "map": spec, "seed": 0, "decisions": robot["n"],
                             "robot_median_ms": robot["median"], "robot_p95_ms": robot["p95"],
                             "robot_mean_ms": robot["mean"], "step_median_ms": step["median"],
                             "step_p95_ms": step["p95"], "step_mean_ms": step["mean"],
                             "bin_update_median_ms": upd["median"], "paper_robot_ms": PAPER_DECISION_MS,
                             "paper_over_ours": PAPER_DECISION_MS / robot["median"] if robot["median"] else None,
                             "chains": config.chains,
                             "hops_median": float(np.median(t["hops"])) if t["hops"] else None})
                bar.update(1)
    finally:
        bar.close()

    header = ("algorithm", "grid", "robots", "robot med ms", "robot p95 ms", "step med ms", "step p95 ms",
              "BIN upd med ms", "paper/ours") + (("hops med",) if local else ())
    cells = [header] + [(r["algorithm"], r["grid"], str(r["robots"]), f"{r['robot_median_ms']:.3f}",
                         f"{r['robot_p95_ms']:.3f}", f"{r['step_median_ms']:.3f}", f"{r['step_p95_ms']:.3f}",
                         f"{r['bin_update_median_ms']:.3f}",
                         f"{r['paper_over_ours']:.1f}x" if r["paper_over_ours"] else DASH)
                        + ((DASH if r["hops_median"] is None else f"{r['hops_median']:g}",) if local else ())
                        for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(header))]
    print(f"Decision timing: {args.timing_steps} steps per run, one run per combination (map "
          f"random:WxH:seed={MAP_SEED_BASE}, seed 0), time.perf_counter in this process, L = {config.dmpc.horizon}"
          + (f", --chains {config.chains}" if local else ""))
    print("  robot = one robot's turn: legal moves + its planner's decision (proposed: incl. the VBIN update handed "
          "on); step = the whole decision chain + sharing + BIN update (world sensing/arbitration excluded)"
          + ("; hops med = the critical path of a step's decisions in robots, median over the steps (in this "
             "process the robots still decide one after another)" if local else ""))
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
    doc = {"format": TIMING_FORMAT, "command": typed_command(), "argv": list(sys.argv),
           "args": jsonable_args(args), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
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

