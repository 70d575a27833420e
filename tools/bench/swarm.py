"""`swarm bench --swarm`: per-step latency of the real swarm beside the in-process step.

For each swarm size a real `swarm launch` runs (router, world, one process per robot) on a
40x40 generated map. The world reports, per step, the slowest robot in each phase -- sense
(the query), exchange (waiting for everyone's observations + the BIN update), the decision
chain (token hops and planning down the order), and move (the world's arbitration and the next
step event). Start-up is the time from launch until every robot's liveliness token is seen.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.core.result import RunResult
from swarm.net.supervisor import Supervisor, new_run_id
from swarm.planners import PlannerConfig
from swarm.sim import simulate
from tools.bench.options import (DEFAULT_SWARM_MAP, BenchError, int_list, planner_config, require_distributed,
                                 resolve_algorithms)
from world.scenario import build_scenario

log = logging.getLogger(__name__)

PHASES = ("sense", "exchange", "chain_ms", "move_ms", "step_ms")


@dataclass
class SwarmRow:
    robots: int
    steps: int
    startup_s: float
    median: dict[str, float]
    p95: dict[str, float]
    sim_step_ms: float
    identical: bool
    recorded_step_ms: float | None = None  # median step with the recorder on


def in_process_step_ms(scenario, algorithm: str, config: PlannerConfig | None) -> float:
    stamps: list[float] = []
    simulate(scenario, algorithm, config, on_step=lambda k, c: stamps.append(time.perf_counter()))
    return float(np.median(np.diff(stamps))) * 1e3 if len(stamps) > 1 else float("nan")


def swarm_run(scenario, algorithm: str, record: str | None,
              config: PlannerConfig | None = None) -> tuple[Supervisor, RunResult]:
    run_id = new_run_id()
    sup = Supervisor(scenario, algorithm, config or PlannerConfig(), run_id=run_id, join_timeout_s=120.0, record=record)
    return sup, sup.run()


def median_step_ms(sup: Supervisor) -> float:
    timing = sup.timing[1:] or sup.timing
    return float(np.median([t["step_ms"] for t in timing]))


def measure(robots: int, steps: int, algorithm: str, map_spec: str,
            config: PlannerConfig | None = None, record_dir: Path | None = None) -> SwarmRow:
    scenario = build_scenario(map_spec, robots=robots, steps=steps, seed=robots)
    sup, result = swarm_run(scenario, algorithm, None, config)
    ref = simulate(scenario, algorithm, config).result
    timing = sup.timing[1:] or sup.timing  # step 0 includes the first-message warm-up (also below)
    med = {k: float(np.median([t.get(k, 0.0) for t in timing])) for k in PHASES}
    p95 = {k: float(np.percentile([t.get(k, 0.0) for t in timing], 95)) for k in PHASES}
    startup = (sup.ready_at - sup.started_at) if sup.ready_at else float("nan")
    recorded = None
    if record_dir is not None:
        rec, _ = swarm_run(scenario, algorithm, str(record_dir / f"swarm-{robots}.mcap"), config)
        recorded = median_step_ms(rec)
    return SwarmRow(robots, steps, startup, med, p95, in_process_step_ms(scenario, algorithm, config),
                    result.paths == ref.paths, recorded)


def run_swarm_bench(sizes: tuple[int, ...], steps: int, algorithm: str, out: Path,
                    map_spec: str = DEFAULT_SWARM_MAP, config: PlannerConfig | None = None,
                    record: bool = False) -> list[SwarmRow]:
    """One real swarm per size against the in-process step; with ``record`` every size runs a
    second time with the recorder on (files in ``out``)."""
    rows = []
    out.mkdir(parents=True, exist_ok=True)
    for n in sizes:
        log.info("swarm bench: %d robots", n)
        rows.append(measure(n, steps, algorithm, map_spec, config, out if record else None))
        print(format_row(rows[-1]), flush=True)
    write(rows, out, algorithm, map_spec)
    return rows


HEADER = (f"{'robots':>6} {'start-up s':>10} | {'step ms':>15} | {'sense':>11} {'exchange':>11} {'chain':>11} "
          f"{'move':>11} | {'in-process':>10} {'ratio':>6} | same paths | recorded step ms (overhead)")


def format_row(r: SwarmRow) -> str:
    def mp(k: str) -> str:
        return f"{r.median[k]:5.1f}/{r.p95[k]:5.1f}"

    ratio = r.median["step_ms"] / r.sim_step_ms if r.sim_step_ms > 0 else float("nan")
    return (f"{r.robots:>6} {r.startup_s:>10.2f} | {mp('step_ms'):>15} | {mp('sense'):>11} {mp('exchange'):>11} "
            f"{mp('chain_ms'):>11} {mp('move_ms'):>11} | {r.sim_step_ms:>10.2f} {ratio:>6.1f} | "
            f"{'yes' if r.identical else 'NO':>10} | {recorded_text(r)}")


def recorded_text(r: SwarmRow) -> str:
    if r.recorded_step_ms is None:
        return "-"
    return f"{r.recorded_step_ms:.1f} ({100 * (r.recorded_step_ms / r.median['step_ms'] - 1):+.1f} %)"


def write(rows: list[SwarmRow], out: Path, algorithm: str, map_spec: str) -> None:
    with open(out / "swarm.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["robots", "steps", "startup_s", *[f"{k}_median_ms" for k in PHASES],
                    *[f"{k}_p95_ms" for k in PHASES], "sim_step_ms", "identical_paths", "recorded_step_median_ms"])
        for r in rows:
            w.writerow([r.robots, r.steps, f"{r.startup_s:.3f}", *[f"{r.median[k]:.3f}" for k in PHASES],
                        *[f"{r.p95[k]:.3f}" for k in PHASES], f"{r.sim_step_ms:.3f}", r.identical,
                        "" if r.recorded_step_ms is None else f"{r.recorded_step_ms:.3f}"])
    (out / "swarm.json").write_text(json.dumps({"algorithm": algorithm, "map": map_spec,
                                                "rows": [r.__dict__ for r in rows]}, indent=1))


def run(args: argparse.Namespace) -> int:
    """`swarm bench --swarm`: every ``--swarm-robots`` size for each of ``--algorithms`` (default proposed)."""
    sizes = int_list(args.swarm_robots, "--swarm-robots")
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
                        map_spec=args.swarm_map, config=config, record=args.swarm_record)
    print(f"wrote {Path(args.out)}/<algorithm>/swarm.csv, swarm.json; {time.perf_counter() - t0:.1f} s")
    return 0
