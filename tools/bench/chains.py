"""`swarm bench --chains local` (the tables' rows): local decision chains against the single chain.

For every row of the chosen tables and every algorithm that has local chains (default:
``proposed``; swarm.core.chains), each trial runs twice on the same instance as the tables'
(trial i: map ``random:WxH:seed={1000+i}``, scenario seed i): once with the paper's single chain
and once with local chains. Per row we report Cov_ave % at the paper's step limit both ways, the
difference (local - single, in points), and the critical path of a step's decisions in robots
(``StepRecord.hops``: the single chain's is every robot, N; local chains' is the longest run of
robots each waiting for the one before), as the median over the steps and trials of the row, with
how many trials kept the single chain's paths. Rows that share their runs in the tables (Table III
N = 4 and Table IV 20x20) share them here too. No run goes past the limit (``--extend`` is no
option here) and there are no figures. Written to chains.csv, chains.md and chains.json in
``--out``; the tables' own files are left alone.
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
from typing import Any, Sequence

import numpy as np

from swarm.core.metrics import run_metrics
from swarm.planners import PlannerConfig, make_planner
from swarm.sim import simulate
from tools.bench.options import jsonable_args, require_local_chains, typed_command
from tools.bench.rows import MAP_SEED_BASE, Row, twin_groups
from tools.bench.tables import DASH, _grid_text, resolve_table_options, table_heading
from tools.bench.trials import grid_of, progress, run_tasks
from world.maps import reachable_mask
from world.scenario import build_scenario

CHAINS_FORMAT = "binswarm.bench.chains/1"
MODES = ("single", "local")


def chain_trial(row: Row, algorithm: str, trial: int, config: PlannerConfig) -> dict:
    """One trial of ``row`` (the tables' instance) with each chain mode: coverage at the limit,
    free coverage, the critical path per step, and whether the paths are the single chain's."""
    spec = row.map_spec(trial)
    grid = grid_of(spec)
    scenario = build_scenario(spec, robots=row.robots, steps=row.steps, seed=trial, targets=row.targets, grid=grid)
    reach = reachable_mask(grid, scenario.starts)
    record: dict[str, Any] = {"trial": trial, "map": spec, "seed": trial}
    paths = {}
    for mode in MODES:
        out = simulate(scenario, algorithm, dataclasses.replace(config, chains=mode))
        paths[mode] = out.result.paths
        m = run_metrics([np.asarray(p, dtype=np.int64) for p in out.result.paths], grid.obstacles, scenario.targets,
                        row.steps, reachable=reach)
        record[mode] = {"cov": m.cov, "free_cov": m.free_cov, "hops": [r.hops for r in out.records]}
    record["same_paths"] = paths["single"] == paths["local"]
    return record


def chain_batch(row: Row, algorithm: str, trials: Sequence[int], config: PlannerConfig) -> dict:
    """A pool task: several trials of one (row, algorithm). Top-level so spawn can pickle it."""
    return {"row": row, "algorithm": algorithm, "records": [chain_trial(row, algorithm, i, config) for i in trials]}


def summarise(row: Row, algorithm: str, records: list[dict]) -> dict:
    """One row's comparison; the trials in trial order (the means the tables would compute)."""
    records = sorted(records, key=lambda r: r["trial"])
    out: dict[str, Any] = {"table": row.table, "row": row.row_id, "label": row.label, "size": row.size,
                           "steps": row.steps, "robots": row.robots, "algorithm": algorithm, "trials": len(records)}
    for mode in MODES:
        cov = np.array([r[mode]["cov"] for r in records], dtype=np.float64)  # as aggregate() means them
        hops = np.array([h for r in records for h in r[mode]["hops"]], dtype=float)
        out[f"cov_{mode}"] = 100.0 * float(cov.mean())
        out[f"free_cov_{mode}"] = 100.0 * float(np.mean([r[mode]["free_cov"] for r in records]))
        out[f"hops_{mode}_median"] = float(np.median(hops)) if hops.size else None
        out[f"hops_{mode}_mean"] = float(hops.mean()) if hops.size else None
        out[f"hops_{mode}_max"] = int(hops.max()) if hops.size else None
    out["dcov"] = out["cov_local"] - out["cov_single"]
    out["same_paths"] = sum(bool(r["same_paths"]) for r in records)
    out["per_trial"] = records
    return out


CSV_COLUMNS = ("table", "size", "steps", "robots", "algorithm", "trials", "cov_single", "cov_local", "dcov",
               "free_cov_single", "free_cov_local", "hops_single_median", "hops_local_median", "hops_local_mean",
               "hops_local_max", "same_paths")
_CSV_FORMATS = {"cov_single": "{:.4f}", "cov_local": "{:.4f}", "dcov": "{:+.4f}", "free_cov_single": "{:.4f}",
                "free_cov_local": "{:.4f}", "hops_single_median": "{:g}", "hops_local_median": "{:g}",
                "hops_local_mean": "{:.3f}"}


def write_csv(path: Path, summaries: Sequence[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for s in summaries:
            w.writerow(["" if s[k] is None else _CSV_FORMATS.get(k, "{}").format(s[k]) for k in CSV_COLUMNS])


def _hops(x: float | None) -> str:
    return DASH if x is None else f"{x:g}"


def _cells(s: dict) -> tuple[str, ...]:
    return (s["label"], str(s["steps"]), s["algorithm"], f"{s['cov_single']:.2f}", f"{s['cov_local']:.2f}",
            f"{s['dcov']:+.2f}", _hops(s["hops_single_median"]), _hops(s["hops_local_median"]),
            _hops(s["hops_local_max"]), f"{s['same_paths']}/{s['trials']}")


HEADER = ("row", "steps", "algorithm", "single Cov %", "local Cov %", "dCov", "hops single", "hops local",
          "local max", "same paths")
MD_HEADER = ("row", "steps", "algorithm", "Cov % single chain", "Cov % local chains", "dCov (points)",
             "hops per step, single", "hops per step, local", "hops, local max", "same paths")


def separations(algorithms: Sequence[str], config: PlannerConfig) -> str:
    """Each algorithm's separation under local chains, for the reports."""
    local = dataclasses.replace(config, chains="local")
    return ", ".join(f"{a} {make_planner(a, local).separation()}" for a in algorithms)


def legend(algorithms: Sequence[str], config: PlannerConfig) -> list[str]:
    return ["Cov % at the paper's step limit, the same instances with each chain; dCov = local - single (points);",
            "hops = the critical path of a step's decisions in robots (single chain: N), median over the row's "
            "steps and trials (local max: the longest);",
            "same paths = trials whose local-chain paths are the single chain's; robots farther apart (Chebyshev "
            f"cells) than the separation decide at once: {separations(algorithms, config)}"] + (
            ["proposed plans on the local VBIN under local chains (with the single chain on the whole grid's, as in "
             "the tables), so its paths may differ even where the critical path is N"] if whole_grid_vbin(
                algorithms, config) else [])


def whole_grid_vbin(algorithms: Sequence[str], config: PlannerConfig) -> bool:
    """Whether proposed runs the literal (whole-grid) VBIN with the single chain: local chains
    always use the local one (swarm.planners.proposed)."""
    single = dataclasses.replace(config, chains="single")
    return "proposed" in algorithms and getattr(make_planner("proposed", single), "vbin_radius", 0) is None


def format_text(tables: Sequence[int], rows: Sequence[Row], summaries: Sequence[dict], trials: int,
                algorithms: Sequence[str], config: PlannerConfig) -> str:
    lines = ["Local decision chains (--chains local) against the single chain, on the tables' rows"]
    lines += ["  " + x for x in legend(algorithms, config)]
    for t in tables:
        trows = [r for r in rows if r.table == t]
        if not trows:
            continue
        cells: list[tuple[str, ...] | None] = [HEADER]
        for row in trows:
            group = [_cells(s) for s in summaries if s["row"] == row.row_id]
            cells += ([None] if len(cells) > 1 and len(algorithms) > 1 else []) + group
        lines += ["", table_heading(t, trows, trials)] + _grid_text(cells, set(range(1, len(HEADER))))
    return "\n".join(lines)


def format_markdown(tables: Sequence[int], rows: Sequence[Row], summaries: Sequence[dict], trials: int,
                    algorithms: Sequence[str], config: PlannerConfig, command: str, wall: float) -> str:
    runs = 2 * len(rows) * len(algorithms) * trials
    out = ["# Benchmark: local decision chains against the single chain, on Tables III and IV", "",
           "Reproduce with:", "", "```", command, "```", "",
           f"{runs} runs in {wall:.1f} s wall ({platform.python_implementation()} {platform.python_version()}, "
           f"{os.cpu_count()} CPUs); trial i of a row: map random:WxH:seed={MAP_SEED_BASE}+i, scenario seed i "
           "(the tables' instances), each run with the single chain and with local chains. "
           + " ".join(legend(algorithms, config)), ""]
    for t in tables:
        trows = [r for r in rows if r.table == t]
        if not trows:
            continue
        out += [f"## {table_heading(t, trows, trials)}", "", "| " + " | ".join(MD_HEADER) + " |",
                "|---|---:|---|" + "---:|" * (len(MD_HEADER) - 3)]
        for row in trows:
            out += ["| " + " | ".join(_cells(s)) + " |" for s in summaries if s["row"] == row.row_id]
        out.append("")
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    """The tables' rows with each chain mode, as ``args`` ask: print the comparison, write its files."""
    started = time.perf_counter()
    jobs, tables, rows, algorithms, config = resolve_table_options(args, ["proposed"])
    require_local_chains(algorithms, config)

    work = []
    for row, twins in twin_groups(rows):
        for alg in algorithms:
            for lo in range(0, args.trials, args.chunk):
                trials = list(range(lo, min(lo + args.chunk, args.trials)))
                work.append(((row, twins, len(trials)), (row, alg, trials, config)))
    work.sort(key=lambda t: -t[0][0].cost() * t[0][2])  # biggest first
    collected: dict[tuple[str, str], list[dict]] = {}
    bar = progress(len(rows) * len(algorithms) * args.trials, args.quiet)
    try:
        for (row, twins, n), res in run_tasks(chain_batch, work, jobs):
            for r in (row, *twins):  # twins share the maps, robots and steps: the same runs
                collected.setdefault((r.row_id, res["algorithm"]), []).extend(res["records"])
            bar.update(n * (1 + len(twins)))
    finally:
        bar.close()

    summaries = [summarise(row, alg, collected[(row.row_id, alg)]) for row in rows for alg in algorithms]
    print(format_text(tables, rows, summaries, args.trials, algorithms, config))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = typed_command()
    wall = time.perf_counter() - started
    csv_path, md_path, json_path = out / "chains.csv", out / "chains.md", out / "chains.json"
    write_csv(csv_path, summaries)
    md_path.write_text(format_markdown(tables, rows, summaries, args.trials, algorithms, config, command, wall))
    doc = {"format": CHAINS_FORMAT, "command": command, "argv": list(sys.argv), "args": jsonable_args(args),
           "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "config": dataclasses.asdict(config),
           "map_seed_base": MAP_SEED_BASE, "tables": tables, "algorithms": algorithms, "trials": args.trials,
           "jobs": jobs, "wall_s": wall,
           "separation": {a: make_planner(a, dataclasses.replace(config, chains="local")).separation()
                          for a in algorithms},
           "results": summaries}
    json_path.write_text(json.dumps(doc) + "\n")
    print(f"\nwrote {csv_path}, {md_path}, {json_path}")
    simulated = 2 * sum(key[2] for key, _ in work)
    shared = "" if simulated == 2 * len(rows) * len(algorithms) * args.trials else \
        f", {simulated} simulated (rows sharing maps share runs)"
    print(f"bench --chains local: {2 * len(rows) * len(algorithms) * args.trials} runs ({len(rows)} rows x "
          f"{len(algorithms)} algorithm{'s' if len(algorithms) != 1 else ''} x {args.trials} trials x 2 chain modes"
          f"{shared}) in {time.perf_counter() - started:.1f} s wall with {jobs} job{'s' if jobs != 1 else ''}")
    return 0


__all__ = ["CHAINS_FORMAT", "CSV_COLUMNS", "chain_trial", "run", "summarise"]
