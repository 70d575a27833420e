"""`swarm bench --sight LIST`: how much of binswarm's gap to the known-map oracle is not knowing
the map.

binswarm plans on what its robots have sensed: their 3x3 windows. Here it also knows the true
obstacles up to R cells beyond every sensed cell (R in LIST; 0: exactly as it runs; ``all``: the
whole map), as if the robots had a (2R + 3) x (2R + 3) obstacle sensor but still searched only
their 3x3 windows. Each row's trials are the instances of `swarm bench` (R = 0 reproduces its
binswarm column), and the table gives the median steps until every cell is searched against the
oracle's on the same instances. Reading the true map, this is a measurement, not a planner: it
runs in the bench only.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from swarm.core.belief import Belief
from swarm.core.geometry import dilate
from swarm.planners import Decision, DecisionContext, Planner, PlannerConfig, make_planner
from tools.bench.options import (BenchError, check_loadable, check_trials, require_local_chains, resolve_jobs,
                                 typed_command)
from tools.commands import planner_config
from tools.bench.rows import resolve_rows, twin_groups
from tools.bench.trials import progress, run_tasks, run_trials
from tools.plots import pyplot

FORMAT = "binswarm.bench.sight/1"
ALL = None  # sight: the whole map
SIGHT_ALGORITHM = "binswarm"
ORACLE = "oracle"  # in place of a sight: the oracle's runs on the same instances (the yardstick)


def parse_sight(text: str) -> list[int | None]:
    """``0,1,2,all`` -> [0, 1, 2, None]; ValueError (with the bad item) for anything else."""
    out: list[int | None] = []
    for item in (x.strip() for x in text.split(",")):
        if item == "all":
            out.append(ALL)
        elif item.isdigit():
            out.append(int(item))
        else:
            raise ValueError(f"--sight: {item!r} is neither a number of cells (0, 1, 2, ...) nor 'all'")
    if not out:
        raise ValueError("--sight: give at least one value, e.g. 0,1,2,all")
    return list(dict.fromkeys(out))


def sight_label(sight: int | None) -> str:
    return "whole map" if sight is ALL else "sensed only" if sight == 0 else f"+{sight} cell{'s' if sight > 1 else ''}"


def _reach(mask: np.ndarray, cells: int) -> np.ndarray:
    """The cells within ``cells`` king moves of ``mask``."""
    for _ in range(cells):
        mask = dilate(mask)
    return mask


def sighted(belief: Belief, truth: np.ndarray, sight: int | None) -> Belief:
    """The belief with the true obstacles within ``sight`` cells of its searched cells added (the
    searched cells and the BIN are the belief's own: only obstacles are seen further)."""
    seen = truth if sight is ALL else truth & _reach(belief.searched, sight)
    return dataclasses.replace(belief, obstacle=belief.obstacle | seen)


class SightPlanner(Planner):
    """A planner deciding on its belief plus the true obstacles within ``sight`` cells of it."""

    distributed = False  # it reads the ground truth
    reads_ground_truth = True

    def __init__(self, inner: Planner, sight: int | None) -> None:
        self.inner = inner
        self.config = inner.config
        self.name = inner.name  # type: ignore[misc]
        self.sight = sight
        self.truth: np.ndarray | None = None

    def bind_ground_truth(self, obstacles: np.ndarray, starts: np.ndarray, seed: int, budget: int) -> None:
        self.truth = np.asarray(obstacles, bool)

    def _seeing(self, ctx: DecisionContext) -> DecisionContext:
        if self.truth is None:
            raise RuntimeError("SightPlanner: bind_ground_truth was not called before the run")
        return dataclasses.replace(ctx, belief=sighted(ctx.belief, self.truth, self.sight))

    def begin_step(self, token, ctx: DecisionContext) -> None:
        self.inner.begin_step(token, self._seeing(ctx))

    def decide(self, ctx: DecisionContext, token, legal: np.ndarray) -> Decision:
        return self.inner.decide(self._seeing(ctx), token, legal)


def run_sight_batch(row, sight: int | None | str, trials: Sequence[int], config: PlannerConfig, extend: int) -> dict:
    """Steps to 100 % of all cells of each trial: binswarm with ``sight``, or the oracle for
    ``sight == ORACLE`` (worker; module level so that it pickles)."""
    out = []
    for trial in trials:
        if sight == ORACLE:
            record, _, _ = run_trials(row, ORACLE, trial, config, extend)
        else:
            record, _, _ = run_trials(row, SIGHT_ALGORITHM, trial, config, extend,
                                      make=lambda: SightPlanner(make_planner(SIGHT_ALGORITHM, config), sight))
        out.append(record["steps_to_100_all"])
    return {"trials": list(trials), "steps": out}


def summarise(steps: list[int | None], oracle_median: float | None) -> dict:
    reached = [s for s in steps if s is not None]
    median = float(np.median(reached)) if reached else None  # as `swarm bench`: over the runs that got there
    return {"median": median, "mean": float(np.mean(reached)) if reached else None, "reached": len(reached),
            "trials": len(steps), "vs_oracle": None if median is None or not oracle_median else median / oracle_median}


def _fmt(value: float | None, digits: int = 1) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def format_text(rows: list, sights: list[int | None], table: dict, trials: int, extend: int) -> str:
    lines = [f"What seeing obstacles further is worth to binswarm: steps to 100 % of all cells "
             f"({trials} trials per row, runs continued to {extend}x the step limit; median and mean over the "
             f"runs that got there)",
             f"{'row':<8} {'binswarm knows':<14} {'median':>7} {'mean':>7} {'reached':>8} {'x oracle':>9}"]
    for row in rows:
        for sight in [*sights, ORACLE]:
            s = table[(row.row_id, sight)]
            label = "(the oracle)" if sight == ORACLE else sight_label(sight)
            lines.append(f"{row.label:<8} {label:<14} {_fmt(s['median']):>7} {_fmt(s['mean']):>7} "
                         f"{s['reached']:>4}/{s['trials']:<3} {_fmt(s['vs_oracle'], 2):>9}")
    return "\n".join(lines)


def plot_sight(path: Path, rows: list, sights: list[int | None], table: dict, trials: int) -> None:
    """Median steps to 100 % against how far binswarm sees obstacles, one line per row, with the
    oracle's median as a dashed line of the same colour: where the line crosses 1.15x the oracle is
    what a goal of 1.15x the oracle would need."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    xs = list(range(len(sights)))
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(rows), 1)))
    for colour, row in zip(colours, rows):
        ys = [table[(row.row_id, s)]["median"] for s in sights]
        ax.plot(xs, [np.nan if y is None else y for y in ys], marker="o", color=colour, lw=1.8, label=row.label)
        oracle = table[(row.row_id, ORACLE)]["median"]
        if oracle is not None:
            ax.axhline(oracle, color=colour, ls="--", lw=1.0)
            ax.axhline(1.15 * oracle, color=colour, ls=":", lw=1.0)
    ax.set_xticks(xs, [sight_label(s) for s in sights])
    ax.set_xlabel("obstacles binswarm knows beyond its 3x3 windows")
    ax.set_ylabel("median steps to 100 % of all cells")
    ax.set_title(f"binswarm seeing further ({trials} trials per point); dashed: oracle, dotted: 1.15x oracle",
                 fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_sight_bench(rows: list, sights: list[int | None], trials: int, config: PlannerConfig, extend: int,
                    jobs: int, out: Path, quiet: bool, command: str, plots: bool = True) -> dict:
    """Run every (row, sight) and the oracle over ``trials`` instances; print and write the table."""
    started = time.perf_counter()
    chunk = 5
    tasks = [(row, sight, list(range(lo, min(lo + chunk, trials))))
             for row in rows for sight in [*sights, ORACLE] for lo in range(0, trials, chunk)]
    tasks.sort(key=lambda t: -t[0].cost())
    steps: dict[tuple[str, object], dict[int, int | None]] = {}
    bar = progress(len(rows) * (len(sights) + 1) * trials, quiet)
    try:
        work = [((row.row_id, sight), (row, sight, ts, config, extend)) for row, sight, ts in tasks]
        for key, res in run_tasks(run_sight_batch, work, jobs):
            steps.setdefault(key, {}).update(zip(res["trials"], res["steps"]))
            bar.update(len(res["trials"]))
    finally:
        bar.close()
    table = {}
    for row in rows:
        per = {sight: [steps[(row.row_id, sight)][t] for t in range(trials)] for sight in [*sights, ORACLE]}
        oracle = summarise(per[ORACLE], None)["median"]
        for sight, values in per.items():
            table[(row.row_id, sight)] = summarise(values, oracle) | {"per_trial": values}
    print(format_text(rows, sights, table, trials, extend))
    wall = time.perf_counter() - started
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "sight.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "knows", "median_steps_to_100", "mean_steps_to_100", "reached", "trials", "vs_oracle"])
        for (rid, sight), s in table.items():
            w.writerow([rid, ORACLE if sight == ORACLE else sight_label(sight), _fmt(s["median"]),
                        _fmt(s["mean"]), s["reached"], s["trials"], _fmt(s["vs_oracle"], 3)])
    doc = {"format": FORMAT, "command": command, "argv": list(sys.argv), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
           "cpus": os.cpu_count(), "config": dataclasses.asdict(config), "trials": trials, "extend": extend,
           "wall_s": wall, "results": [{"row": rid, "sight": "all" if sight is ALL else sight} | s
                                       for (rid, sight), s in table.items()]}
    (out / "sight.json").write_text(json.dumps(doc, indent=1) + "\n")
    written = [out / "sight.csv", out / "sight.json"]
    if plots:
        plot_sight(out / "sight.png", rows, sights, table, trials)
        written.append(out / "sight.png")
    print(f"wrote {', '.join(map(str, written))}; {wall:.1f} s wall with {jobs} job{'s' if jobs != 1 else ''}")
    return doc


def run(args: argparse.Namespace) -> int:
    """`swarm bench --sight LIST` on the rows of ``--tables``/``--rows``, ``--trials`` instances each."""
    try:
        sights = parse_sight(args.sight)
    except ValueError as e:
        raise BenchError(str(e)) from None
    check_trials(args)
    jobs = resolve_jobs(args)
    rows = [row for row, _ in twin_groups(resolve_rows(args)[1])]  # twins share their instances
    check_loadable([SIGHT_ALGORITHM, ORACLE])
    config = planner_config(args)
    require_local_chains([SIGHT_ALGORITHM, ORACLE], config)
    run_sight_bench(rows, sights, args.trials, config, args.extend, jobs, Path(args.out) / "sight", args.quiet,
                    typed_command(), plots=not args.no_plots)
    return 0
