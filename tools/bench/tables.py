"""`swarm bench` (the default mode): the paper's Tables III and IV on seeded generated maps.

* Table III: 20x20, 45 steps, 60 targets, N = 2, 3, 4, 5 robots.
* Table IV: 4 robots, 50 targets, W x H = 20x20/45, 40x20/90, 40x30/135, 40x40/180 steps
  (W columns, H rows).

Every algorithm runs the same trials (tools/bench/trials.py), split into (row, algorithm, batch
of ``--chunk`` trials) tasks in a process pool; the default algorithms are all registered ones,
the known-map ``oracle`` (the achievable bound) included. Per (row, algorithm) we report Cov_ave %,
Std (fraction, N-1), Suc_ave % (the paper's eqs. 24-26) and free coverage at the paper's step
limit; median steps to 95 %/100 % free coverage and median / mean steps to 100 % of *all* cells
(obstacle cells count: they are searched when sensed from a neighbour; generated maps make every
cell coverable), each over the runs that reach it (with how many did); and the mean decision time
per robot per step within the limit. Runs go on to ``--extend`` times the limit for the steps-to
numbers. Rows that share maps, robots and steps and differ only in the number of targets (Table
III N = 4 and Table IV 20x20) share their runs: no planner sees the targets, so only Suc is
recomputed per row. Per table, a side-by-side table puts ``binswarm``, ``frontier``, ``proposed``
and ``oracle`` (those that ran) next to each other with the naive bound ceil((cells - 9 N) / (5 N)).

The paper's maps are not published ("complex obstacles with narrow passages"), so our numbers
come from different maps; the paper's are printed beside ours for reference (tools/paper.py).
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
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from swarm.core.metrics import aggregate
from swarm.planners import ALGORITHMS
from swarm.planners.oracle import naive_bound
from tools.bench.options import (EXTEND, BenchError, check_loadable, check_trials, jsonable_args, resolve_algorithms,
                                 resolve_jobs, typed_command)
from tools.commands import planner_config
from tools.bench.rows import MAP_SEED_BASE, Row, resolve_rows, twin_groups
from tools.bench.trials import progress, run_batch, run_tasks
from tools.paper import PAPER_ALGORITHMS, TABLE3_SETUP, TABLE4_SETUP, paper_result
from tools.plots import pyplot

FORMAT = "binswarm.bench/1"
DASH = "—"


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


# --------------------------------------------------------------------------- summaries


def summarise(row: Row, algorithm: str, records: list[dict], metrics: list) -> dict:
    """One row's figures; records and their metrics in trial order, whatever order the pool
    finished them in, so that means (float sums) are the same on every run."""
    pairs = sorted(zip(records, metrics), key=lambda p: p[0]["trial"])
    records = [r for r, _ in pairs]
    agg = aggregate([m for _, m in pairs])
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



def resolve_table_options(args: argparse.Namespace, default_algorithms: Sequence[str]):
    """The options the tables and the chains comparison share, checked: (jobs, tables, rows,
    algorithms, config)."""
    check_trials(args)
    if args.chunk <= 0:
        raise BenchError(f"--chunk must be >= 1, got {args.chunk}")
    jobs = resolve_jobs(args)
    tables, rows = resolve_rows(args)
    algorithms = resolve_algorithms(args.algorithms, default_algorithms)
    config = planner_config(args)
    check_loadable(algorithms)
    return jobs, tables, rows, algorithms, config


def run(args: argparse.Namespace) -> int:
    """Tables III/IV as ``args`` ask: print them, write the CSV, Markdown, JSON and figures."""
    started = time.perf_counter()
    jobs, tables, rows, algorithms, config = resolve_table_options(args, ALGORITHMS)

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

    bar = progress(total_runs, args.quiet)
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
    command = typed_command()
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
        "args": jsonable_args(args),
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

