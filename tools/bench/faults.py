"""`swarm bench --faults`: what each fault costs a real swarm, in time and coverage.

Every fault of `swarm launch --fault` runs once on the same scenario as a clean run; the table
gives the wall time of the whole run (start-up included) and the final coverage, each against
the clean run, plus what the supervisor reported and whether the run's recording re-runs with
the core (`swarm replay --verify`: every decision, or how many mismatch); for a freeze, how soon
after its SIGCONT the frozen robot moves again (from the recording's log times).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from swarm.net.faults import FaultSpecError, parse_fault
from swarm.net.supervisor import Supervisor, new_run_id
from swarm.planners import PlannerConfig, planner_class
from tools.bench.options import BenchError, require_distributed, require_local_chains, resolve_algorithms
from tools.commands import planner_config
from tools.recording import RunIndex, read_recording
from tools.replay import verify
from world.scenario import build_scenario

DEFAULT_FAULTS = ("kill:robot1@40", "stop:robot2@40:1.5s", "restart:robot0@40", "kill:world@40",
                  "kill:recorder@40", "garbage:all@1", "drop:vbin:0.3", "delay:vbin:100")
ROBOTS = 4


@dataclass
class FaultRow:
    fault: str
    seconds: float
    coverage: float
    extra_s: float
    coverage_delta: float
    same_paths: bool
    died: list[int]
    events: int
    verified: str  # `swarm replay --verify` of the run's recording: "all N" decisions, or "M mismatches in N"
    back_s: float | None = None  # a stop fault: from SIGCONT to the robot's first move in a step after it


def one_run(scenario, algorithm: str, config: PlannerConfig, faults, record: Path, deadline: float | None):
    """(result, wall seconds, the supervisor's events, seconds from each stop fault's SIGCONT to
    the frozen robot's first move after it: None for the other faults)."""
    run_id = new_run_id()
    sup = Supervisor(scenario, algorithm, config, run_id=run_id, faults=faults, record=str(record), deadline_s=deadline)
    wall_of_monotonic = time.time() - time.monotonic()
    t0 = time.perf_counter()
    result = sup.run()
    back = None
    for f in faults:
        if f.action == "stop" and f.robot is not None and str(f) in sup.fault_times:
            back = moving_again_s(record, f.robot, sup.fault_times[str(f)] + f.duration_s + wall_of_monotonic)
    return result, time.perf_counter() - t0, sup.events, back


def moving_again_s(record: Path, robot: int, resumed_at: float) -> float | None:
    """Seconds from ``resumed_at`` (wall time of the SIGCONT) to the first step event that shows
    ``robot`` on a new cell, read from the recording's log times; None if it never moved again."""
    index = RunIndex.of(read_recording(record))
    events = [index.steps[k].event for k in sorted(index.steps) if index.steps[k].event is not None]
    for before, after in zip(events, events[1:]):
        if after.log_time / 1e9 > resumed_at and after.msg.positions[robot] != before.msg.positions[robot]:
            return after.log_time / 1e9 - resumed_at
    return None


def verified(record: Path) -> str:
    """The recording re-run with the core, in a few words."""
    v = verify(read_recording(record))
    text = f"all {v.decisions}" if v.ok else f"{len(v.mismatches)} mismatches in {v.decisions}"
    return text if v.unverified_tail is None else f"{text}, to step {v.unverified_tail} (cut there)"


def run_fault_bench(specs: tuple[str, ...], map_spec: str, robots: int, steps: int, algorithm: str, out: Path,
                    config: PlannerConfig, deadline: float | None = None) -> list[FaultRow]:
    out.mkdir(parents=True, exist_ok=True)
    scenario = build_scenario(map_spec, robots=robots, steps=steps, seed=3)
    faults = [parse_fault(s, robots) for s in specs]
    clean, clean_s, _, _ = one_run(scenario, algorithm, config, [], out / "clean.mcap", deadline)
    rows = [FaultRow("none", clean_s, clean.coverage[-1], 0.0, 0.0, True, [], 0, verified(out / "clean.mcap"))]
    print(format_row(rows[0]), flush=True)
    for spec, fault in zip(specs, faults):
        name = spec.replace(":", "_").replace("@", "_").replace("/", "_")
        result, secs, events, back = one_run(scenario, algorithm, config, [fault], out / f"{name}.mcap", deadline)
        rows.append(FaultRow(spec, secs, result.coverage[-1], secs - clean_s, result.coverage[-1] - clean.coverage[-1],
                             result.paths == clean.paths, sorted(result.died_at), len(events),
                             verified(out / f"{name}.mcap"), back))
        print(format_row(rows[-1]), flush=True)
    with open(out / "faults.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(asdict(rows[0])))
        w.writeheader()
        for r in rows:
            w.writerow(asdict(r))
    (out / "faults.json").write_text(json.dumps({"map": map_spec, "robots": robots, "steps": steps,
                                                 "algorithm": algorithm, "rows": [asdict(r) for r in rows]}, indent=1))
    return rows


HEADER = (f"{'fault':<22} {'run s':>6} {'extra s':>8} {'coverage %':>10} {'delta pts':>9}  same paths  "
          f"{'died':<6}  recording verifies  (stop: moving again after SIGCONT)")


def format_row(r: FaultRow) -> str:
    back = "" if r.back_s is None else f"  (moving again {r.back_s:.3f} s after SIGCONT)"
    return (f"{r.fault:<22} {r.seconds:>6.2f} {r.extra_s:>+8.2f} {100 * r.coverage:>10.2f} "
            f"{100 * r.coverage_delta:>+9.2f}  {'yes' if r.same_paths else 'no':<10}  {str(r.died or '-'):<6}  "
            f"{r.verified}{back}")


def run(args: argparse.Namespace) -> int:
    """`swarm bench --faults [LIST]`: each fault (default: one of each kind) against a clean run."""
    specs = DEFAULT_FAULTS if args.faults == "default" else tuple(x for x in args.faults.split(",") if x)
    try:
        for spec in specs:
            parse_fault(spec, ROBOTS)
    except FaultSpecError as e:
        raise BenchError(str(e)) from None
    if args.fault_steps < 1:
        raise BenchError("--fault-steps must be >= 1")
    algorithm = resolve_algorithms(args.algorithms, ["proposed"])[0]
    require_distributed([algorithm], "--faults")
    config = planner_config(args)
    require_local_chains([algorithm], config)
    deadline = planner_class(algorithm).step_deadline_s  # the swarm's default for this planner
    print(f"Faults in a real swarm: {algorithm}, {ROBOTS} robots, {args.swarm_map}, {args.fault_steps} steps, "
          f"deadline {deadline:g} s; each run against the clean one")
    print(HEADER)
    run_fault_bench(specs, args.swarm_map, ROBOTS, args.fault_steps, algorithm, Path(args.out) / "faults", config)
    print(f"wrote {Path(args.out) / 'faults'}/faults.csv, faults.json and the recordings")
    return 0
