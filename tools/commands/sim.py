"""`swarm sim`: one scenario in one process, the reference every swarm run is compared with."""

from __future__ import annotations

import argparse
from pathlib import Path

from swarm.sim import simulate
from tools.commands import check_run_outputs, planner_config, prepare_planner, scenario_from
from tools.plots import plot_fig5


def run(args: argparse.Namespace) -> int:
    scenario = scenario_from(args)
    check_run_outputs(args)
    prepare_planner(args.algorithm)
    config = planner_config(args)
    json_out, plot_out = args.json, args.plot
    if json_out is None and plot_out is None and not args.no_files:
        json_out, plot_out = "out/sim/run.json", "out/sim/fig5.png"
    snapshots = {0, min(10, scenario.steps), scenario.steps}
    out = simulate(scenario, args.algorithm, config, snapshot_steps=snapshots)
    summary = out.result.summary(scenario.grid.obstacles)
    print(summary)
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        out.result.write(json_out)
        print(f"run result: {json_out}")
    if plot_out:
        plot_fig5(scenario.grid.obstacles, out.result.path_arrays(), out.bin_snapshots, plot_out,
                  scenario.targets, summary)
        print(f"plot: {plot_out}")
    return 0
