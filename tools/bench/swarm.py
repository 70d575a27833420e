"""`swarm bench --swarm`: per-step latency of the real swarm beside the in-process step.

For each swarm size a real `swarm launch` runs (router, world, one process per robot) on a
40x40 generated map. The world reports, per step, the slowest robot in each phase -- sense
(the query), exchange (waiting for everyone's observations + the BIN update), the decision
chain (token hops and planning down the order), and move (the world's arbitration and the next
step event). Start-up is the time from launch until every robot's liveliness token is seen.

What scale costs, per size: the CPU time of the whole process tree per step (supervisor with its
router threads, world, recorder, robots: the supervisor reads each child's utime + stime from
/proc, between the first and the final step event), each robot's peak RSS (VmHWM, max and median),
the decision chain's hops per step (the critical path in robots, median; the paper's single chain
runs through every robot counted in, so its hops are the robots alive each step; with
``--chains local`` they are the longest run of robots each waiting for the one before in the step's
schedule, swarm.core.chains, read from the in-process run of the same scenario: the swarm's own
schedule when the paths are the same as `sim`'s) and the chain's ms per hop, and the bytes and
messages a robot receives per step when the robots report them (``rx_bytes``/``rx_msgs`` in the
step timing; "—" otherwise). A size whose run fails is a row with its one-line reason; the next
size still runs. Security (``--swarm-security``): every size runs secured, as `swarm launch` does
by default (mutual TLS, the router's access control, signed messages), and by default once more
``--insecure`` (``--swarm-pairs N``: N pairs in the order ABBA, the medians of each mode's median
steps), so that the row shows what security costs. The swarm and the
in-process run get the same configuration (``--chains`` included); with ``--chains local`` the files go to ``<out>/<algorithm>-local/``, so that they do
not replace the single chain's. The live view (``--swarm-foxglove N``): N alternating pairs of runs
with `launch --foxglove` and a Foxglove client in a process of its own (tools.foxglove.client),
subscribed as the app with the layout is (``--swarm-foxglove-client all``: to every channel;
``none``: no client), and without, for what watching a run costs, and the viewer's own CPU.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.core.result import RunResult
from swarm.net.supervisor import LaunchError, Supervisor, new_run_id
from swarm.net.transport import free_port
from swarm.planners import PlannerConfig
from swarm.sim import simulate
from tools.bench.options import (DEFAULT_SWARM_MAP, BenchError, int_list, require_distributed, require_local_chains,
                                 resolve_algorithms)
from tools.commands import planner_config
from world.scenario import build_scenario

log = logging.getLogger(__name__)

PHASES = ("sense", "exchange", "chain_ms", "move_ms", "step_ms")
RX_KEYS = ("rx_bytes", "rx_msgs")  # per robot and step, in the step timing when the robots count them
CPU_GROUPS = ("supervisor", "world", "recorder", "robots")
NAN = float("nan")
WATCH_TIMEOUT_S = 3600.0  # the client of a watched run: until the server closes, at most this long
CLIENT_EXIT_S = 15.0  # ... and once the run is over, this long for it to see the server close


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
    map: str = ""
    deadline_s: float = NAN
    cpu_ms_per_step: float = NAN  # the whole process tree, between the first and the final step event
    cpu_split_ms: dict[str, float] | None = None  # the same per role group (supervisor = + the router)
    cpu_total_s: float = NAN  # the whole run, start-up and shutdown included
    wall_ms_per_step: float = NAN  # wall time per step between the first and the final step event (a mean)
    rx: dict[str, float] | None = None  # median over steps of RX_KEYS, when the timing has them
    rss_max_mb: float = NAN  # robots' peak RSS (VmHWM): the largest ...
    rss_median_mb: float = NAN  # ... and the median
    hops: float = NAN  # decision-chain hops per step (median): the critical path in robots (module docstring)
    chain_ms_per_hop: float = NAN
    failed: str | None = None  # the run's one-line reason, when it failed
    chains: str = "single"  # the decision chains of both runs (PlannerConfig.chains)
    secure: bool = True  # the row's run was secured (mTLS, ACL, signatures), as `swarm launch` is by default
    insecure_step_ms: float | None = None  # median step of the same scenario --insecure (security "both") ...
    secured_step_ms: float | None = None  # ... against the secured runs' (over the pairs: the median of their medians)
    pairs: int = 0  # secured / --insecure pairs those two come from
    viewed_step_ms: float | None = None  # median step with the live viewer and a client on (--swarm-foxglove) ...
    unviewed_step_ms: float | None = None  # ... against the same runs without (medians of the pairs' medians)
    view_pairs: int = 0
    view_kb_per_step: float | None = None  # what the Foxglove client received per step (median of the pairs)
    view_runs_ms: dict[str, list[float]] | None = None  # each run's median step: "viewed", "unviewed"
    view_cpu_ms: float | None = None  # the viewer process's CPU per step in the watched runs (median)


def in_process(scenario, algorithm: str, config: PlannerConfig | None) -> tuple[float, RunResult, list[int]]:
    """(the median in-process step in ms, the run's result, each step's critical path in robots):
    `swarm sim` on the same scenario."""
    stamps: list[float] = []
    out = simulate(scenario, algorithm, config, on_step=lambda k, c: stamps.append(time.perf_counter()))
    return ((float(np.median(np.diff(stamps))) * 1e3 if len(stamps) > 1 else NAN), out.result,
            [r.hops for r in out.records])


def swarm_run(scenario, algorithm: str, record: str | None,
              config: PlannerConfig | None = None, deadline_s: float | None = None,
              secure: bool = True, foxglove: tuple[str, int] | None = None) -> tuple[Supervisor, RunResult]:
    sup = supervisor(scenario, algorithm, config, deadline_s, secure, record, foxglove)
    return sup, sup.run()


def supervisor(scenario, algorithm: str, config: PlannerConfig | None, deadline_s: float | None, secure: bool,
               record: str | None = None, foxglove: tuple[str, int] | None = None) -> Supervisor:
    return Supervisor(scenario, algorithm, config or PlannerConfig(), run_id=new_run_id(), join_timeout_s=120.0,
                      record=record, deadline_s=deadline_s, secure=secure, foxglove=foxglove, announce_view=False)


def median_step_ms(sup: Supervisor) -> float:
    timing = sup.timing[1:] or sup.timing
    return float(np.median([t["step_ms"] for t in timing]))


def measure(robots: int, steps: int, algorithm: str, map_spec: str,
            config: PlannerConfig | None = None, record_dir: Path | None = None,
            deadline_s: float | None = None, security: str = "on", pairs: int = 1, view_pairs: int = 0,
            view_client: str = "layout") -> SwarmRow:
    """One size: the swarm (secured unless ``security`` is "off"; with "both" also --insecure,
    for the difference: ``pairs`` pairs in the order :func:`abba`, the first secured run being the
    row's), with ``record_dir`` once more with the recorder on, and with ``view_pairs`` that many
    pairs watched live and not."""
    scenario = build_scenario(map_spec, robots=robots, steps=steps, seed=robots)
    config = config or PlannerConfig()
    sim_ms, ref, sim_hops = in_process(scenario, algorithm, config)
    secure = security != "off"
    sup = supervisor(scenario, algorithm, config, deadline_s, secure)
    try:
        result: RunResult | None = sup.run()
        failed = None
    except LaunchError as e:
        result, failed = None, str(e)
        log.warning("swarm bench: %d robots failed: %s", robots, e)
    timing = sup.timing[1:] or sup.timing  # step 0 includes the first-message warm-up (also below)
    med = {k: float(np.median([t.get(k, 0.0) for t in timing])) if timing else NAN for k in PHASES}
    p95 = {k: float(np.percentile([t.get(k, 0.0) for t in timing], 95)) if timing else NAN for k in PHASES}
    startup = (sup.ready_at - sup.started_at) if sup.ready_at else NAN
    recorded = None
    if record_dir is not None and failed is None:
        try:
            rec, _ = swarm_run(scenario, algorithm, str(record_dir / f"swarm-{robots}.mcap"), config, deadline_s, secure)
            recorded = median_step_ms(rec)
        except LaunchError as e:
            log.warning("swarm bench: %d robots, recorded run failed: %s", robots, e)
    row = SwarmRow(robots, steps, startup, med, p95, sim_ms, result is not None and result.paths == ref.paths,
                   recorded, map=map_spec, deadline_s=float(sup.deadline_s), failed=failed, chains=config.chains,
                   secure=secure)
    if security == "both" and failed is None:
        security_pairs(row, scenario, algorithm, config, deadline_s, pairs)
    if view_pairs and failed is None:
        viewer_pairs(row, scenario, algorithm, config, deadline_s, view_pairs, view_client)
    add_costs(row, sup, timing, sim_hops)
    return row


def abba(pairs: int) -> str:
    """The kinds of the runs that follow a row's own run (kind A) in a comparison of ``pairs``
    pairs: B B A A B B ..., so that a box that slows down or speeds up over the minutes they
    take weighs on both kinds alike (A B A B ... puts every B later than its A)."""
    return ("BBAA" * pairs)[:2 * pairs - 1]


def security_pairs(row: SwarmRow, scenario, algorithm: str, config: PlannerConfig, deadline_s: float | None,
                   pairs: int) -> None:
    """``pairs`` secured runs (the row's own is the first) and as many --insecure ones, in the
    order :func:`abba`, into ``row``: the median of each mode's median steps. One pair differs by
    as much as two runs of one mode on a shared box; the medians of several are what to read."""
    secured, insecure = [row.median["step_ms"]], []
    try:
        for kind in abba(pairs):
            secure = kind == "A"
            step = median_step_ms(swarm_run(scenario, algorithm, None, config, deadline_s, secure=secure)[0])
            (secured if secure else insecure).append(step)
    except LaunchError as e:
        log.warning("swarm bench: %d robots, a security pair failed: %s", row.robots, e)
    if insecure:
        row.secured_step_ms, row.insecure_step_ms = float(np.median(secured)), float(np.median(insecure))
        row.pairs = len(insecure)


def watched_run(scenario, algorithm: str, config: PlannerConfig, deadline_s: float | None, secure: bool,
                client: str = "layout") -> tuple[Supervisor, dict]:
    """A run with the live viewer on and a Foxglove client in a process of its own, as the app
    is: subscribed to the layout's topics (tools/foxglove/layout.json), with ``client`` "all" to
    every channel advertised, with "none" no client at all. The client's summary: bytes and
    messages per topic."""
    host, port = "127.0.0.1", free_port()
    if client == "none":
        return swarm_run(scenario, algorithm, None, config, deadline_s, secure, (host, port))[0], {"bytes": 0}
    cmd = [sys.executable, "-m", "tools.foxglove.client", f"ws://{host}:{port}", "--timeout", str(WATCH_TIMEOUT_S),
           *(["--all"] if client == "all" else [])]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True, start_new_session=True)
    out = ""
    try:
        sup, _ = swarm_run(scenario, algorithm, None, config, deadline_s, secure, (host, port))
        out, _ = proc.communicate(timeout=CLIENT_EXIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    try:
        return sup, json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return sup, {"bytes": 0}


def viewer_pairs(row: SwarmRow, scenario, algorithm: str, config: PlannerConfig, deadline_s: float | None,
                 pairs: int, client: str = "layout") -> None:
    """``pairs`` runs watched live and as many not (the row's own run is the first of those), in
    the order :func:`abba`, into ``row``: the medians of each kind's median steps."""
    plain, viewed, kb, cpu = [row.median["step_ms"]], [], [], []
    try:
        for kind in abba(pairs):  # B watched, A not
            if kind == "A":
                plain.append(median_step_ms(swarm_run(scenario, algorithm, None, config, deadline_s, row.secure)[0]))
                continue
            sup, got = watched_run(scenario, algorithm, config, deadline_s, row.secure, client)
            viewed.append(median_step_ms(sup))
            kb.append(got["bytes"] / 1024 / max(row.steps, 1))
            res = sup.resources()
            if res.steps > 0 and "viewer" in res.step_cpu_s:
                cpu.append(res.step_cpu_s["viewer"] / res.steps * 1e3)
    except LaunchError as e:
        log.warning("swarm bench: %d robots, a live-view run failed: %s", row.robots, e)
    if viewed:
        row.unviewed_step_ms, row.viewed_step_ms = float(np.median(plain)), float(np.median(viewed))
        row.view_pairs, row.view_kb_per_step = len(viewed), float(np.median(kb))
        row.view_runs_ms = {"viewed": viewed, "unviewed": plain}
        row.view_cpu_ms = float(np.median(cpu)) if cpu else None


def add_costs(row: SwarmRow, sup: Supervisor, timing: list[dict[str, float]],
              sim_hops: list[int] | None = None) -> None:
    """What the run cost (CPU, memory, messages, chain length) into ``row``; ``sim_hops``: each
    step's critical path in the in-process run (what local chains' hops are read from)."""
    res = sup.resources()
    if res.steps > 0:
        row.cpu_ms_per_step = res.cpu_per_step_s * 1e3
        row.cpu_split_ms = {k: v / res.steps * 1e3 for k, v in res.step_cpu_s.items()}
        row.wall_ms_per_step = res.step_wall_s / res.steps * 1e3
    row.cpu_total_s = sum(res.cpu_s.values())
    if res.robot_hwm_kb:
        row.rss_max_mb = max(res.robot_hwm_kb) / 1024
        row.rss_median_mb = float(np.median(res.robot_hwm_kb)) / 1024
    # a step no move reached the world in time has 0 for every robot key: no measurement; the
    # world's step timing holds the busiest robot's count (the largest over the robots)
    rx = {k: float(np.median([t[k] for t in timing if t.get(k, 0) > 0])) for k in RX_KEYS
          if any(t.get(k, 0) > 0 for t in timing)}
    row.rx = rx or None
    if row.chains == "single":  # one chain through every robot counted in
        hops = [n for k, n in sorted(sup.alive_per_step.items()) if k < row.steps]  # the final event decides nothing
    else:  # the schedule's critical path: the swarm's only when its paths are sim's
        hops = list(sim_hops or [])[:row.steps] if row.identical else []
    if hops:
        row.hops = float(np.median(hops))
        if row.hops > 0 and np.isfinite(row.median["chain_ms"]):
            row.chain_ms_per_hop = row.median["chain_ms"] / row.hops


def out_dir(out: Path, algorithm: str, config: PlannerConfig) -> Path:
    """Where one algorithm's files go: ``<out>/<algorithm>``, ``<out>/<algorithm>-local`` with local chains."""
    return out / (algorithm if config.chains == "single" else f"{algorithm}-{config.chains}")


def run_swarm_bench(sizes: tuple[int, ...], steps: int, algorithm: str, out: Path,
                    map_spec: str = DEFAULT_SWARM_MAP, config: PlannerConfig | None = None,
                    record: bool = False, deadline_s: float | None = None, security: str = "on",
                    pairs: int = 1, view_pairs: int = 0, view_client: str = "layout") -> list[SwarmRow]:
    """One real swarm per size against the in-process step; with ``record`` every size runs a
    second time with the recorder on (files in ``out``). The files are rewritten after each size."""
    rows = []
    out.mkdir(parents=True, exist_ok=True)
    for n in sizes:
        log.info("swarm bench: %d robots", n)
        rows.append(measure(n, steps, algorithm, map_spec, config, out if record else None, deadline_s, security,
                            pairs, view_pairs, view_client))
        print(format_row(rows[-1]), flush=True)
        write(rows, out, algorithm, map_spec, (config or PlannerConfig()).chains)
    return rows


HEADER = (f"{'robots':>6} {'start-up s':>10} | {'step ms':>15} | {'sense':>11} {'exchange':>11} {'chain':>11} "
          f"{'move':>11} | {'in-process':>10} {'ratio':>6} | same paths | recorded step ms (overhead) | "
          f"insecure step ms (security costs) | live view step ms (viewer costs, KB/step) | "
          f"{'CPU ms/step':>11} {'cores':>5} {'hops':>5} {'ms/hop':>6} {'RSS MB max/med':>14} {'rx B/msgs':>11}")


def format_row(r: SwarmRow) -> str:
    def mp(k: str) -> str:
        return f"{r.median[k]:5.1f}/{r.p95[k]:5.1f}"

    ratio = r.median["step_ms"] / r.sim_step_ms if r.sim_step_ms > 0 else float("nan")
    line = (f"{r.robots:>6} {r.startup_s:>10.2f} | {mp('step_ms'):>15} | {mp('sense'):>11} {mp('exchange'):>11} "
            f"{mp('chain_ms'):>11} {mp('move_ms'):>11} | {r.sim_step_ms:>10.2f} {ratio:>6.1f} | "
            f"{'yes' if r.identical else 'NO':>10} | {recorded_text(r)} | {security_text(r)} | {viewer_text(r)} | "
            f"{r.cpu_ms_per_step:>11.1f} {cores_text(r):>5} {r.hops:>5g} {r.chain_ms_per_hop:>6.2f} {f'{r.rss_max_mb:.0f}/{r.rss_median_mb:.0f}':>14} {rx_text(r):>11}")
    return line + (f" | FAILED: {r.failed}" if r.failed else "")


def cores_text(r: SwarmRow) -> str:
    """CPU per step over wall time per step: how many cores the swarm kept busy."""
    if not (r.wall_ms_per_step > 0 and np.isfinite(r.cpu_ms_per_step)):
        return "—"
    return f"{r.cpu_ms_per_step / r.wall_ms_per_step:.2f}"


def rx_text(r: SwarmRow) -> str:
    """Bytes / messages received per robot per step, "—" when the robots do not report them."""
    if not r.rx:
        return "—"
    return "/".join(f"{r.rx[k]:.0f}" if k in r.rx else "—" for k in RX_KEYS)


def recorded_text(r: SwarmRow) -> str:
    return _beside(r.recorded_step_ms, r.median["step_ms"])


def security_text(r: SwarmRow) -> str:
    """The insecure runs' median step, and what security adds to it (over ``r.pairs`` pairs)."""
    text = _beside(r.insecure_step_ms, r.secured_step_ms or NAN, reverse=True)
    return text if r.pairs <= 1 else f"{text}, {r.pairs} pairs"


def viewer_text(r: SwarmRow) -> str:
    """The watched runs' median step and what the live viewer adds (over ``r.view_pairs`` pairs)."""
    if r.viewed_step_ms is None or r.unviewed_step_ms is None:
        return "-"
    more = r.viewed_step_ms / r.unviewed_step_ms - 1
    cpu = "" if r.view_cpu_ms is None else f", viewer CPU {r.view_cpu_ms:.1f} ms/step"
    return (f"{r.viewed_step_ms:.1f} ({100 * more:+.1f} %, {r.view_kb_per_step:.0f} KB/step{cpu}"
            f"{f', {r.view_pairs} pairs' if r.view_pairs > 1 else ''})")


def _beside(other: float | None, step: float, reverse: bool = False) -> str:
    """``other`` ms and, in %, how much longer ``step`` is (``reverse``) or ``other`` is than ``step``."""
    if other is None:
        return "-"
    more = step / other - 1 if reverse else other / step - 1
    return f"{other:.1f} ({100 * more:+.1f} %)"


def _num(x: float | None, fmt: str = ".3f") -> str:
    return "" if x is None or not np.isfinite(x) else format(x, fmt)


def write(rows: list[SwarmRow], out: Path, algorithm: str, map_spec: str, chains: str = "single") -> None:
    with open(out / "swarm.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["robots", "steps", "startup_s", *[f"{k}_median_ms" for k in PHASES],
                    *[f"{k}_p95_ms" for k in PHASES], "sim_step_ms", "identical_paths", "recorded_step_median_ms",
                    "map", "deadline_s", "cpu_ms_per_step", *[f"cpu_{g}_ms_per_step" for g in CPU_GROUPS],
                    "wall_ms_per_step",
                    "cpu_total_s", *[f"{k}_per_robot_step" for k in RX_KEYS], "rss_max_mb", "rss_median_mb",
                    "chain_hops", "chain_ms_per_hop", "failed", "chains", "secure", "insecure_step_median_ms",
                    "secured_step_median_ms", "security_pairs", "viewed_step_median_ms", "unviewed_step_median_ms",
                    "view_pairs", "view_kb_per_step", "view_cpu_ms_per_step"])
        for r in rows:
            split = r.cpu_split_ms or {}
            w.writerow([r.robots, r.steps, f"{r.startup_s:.3f}", *[f"{r.median[k]:.3f}" for k in PHASES],
                        *[f"{r.p95[k]:.3f}" for k in PHASES], f"{r.sim_step_ms:.3f}", r.identical,
                        "" if r.recorded_step_ms is None else f"{r.recorded_step_ms:.3f}",
                        r.map, _num(r.deadline_s, "g"), _num(r.cpu_ms_per_step),
                        *[_num(split.get(g)) for g in CPU_GROUPS],
                        _num(r.wall_ms_per_step),
                        _num(r.cpu_total_s), *[_num((r.rx or {}).get(k), ".1f") for k in RX_KEYS],
                        _num(r.rss_max_mb, ".1f"), _num(r.rss_median_mb, ".1f"), _num(r.hops, "g"),
                        _num(r.chain_ms_per_hop), r.failed or "", r.chains, r.secure,
                        _num(r.insecure_step_ms), _num(r.secured_step_ms), r.pairs, _num(r.viewed_step_ms),
                        _num(r.unviewed_step_ms), r.view_pairs, _num(r.view_kb_per_step, ".1f"),
                        _num(r.view_cpu_ms, ".2f")])
    (out / "swarm.json").write_text(json.dumps({"algorithm": algorithm, "map": map_spec, "chains": chains,
                                                "rows": [_jsonable(r.__dict__) for r in rows]}, indent=1))
    (out / "swarm.md").write_text(markdown(rows, algorithm, map_spec, chains))


def _jsonable(x):
    """NaN as null (JSON has no NaN)."""
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    return x


def markdown(rows: list[SwarmRow], algorithm: str, map_spec: str, chains: str = "single") -> str:
    """The README's table: ms median / p95 per step (the phases are the slowest robot's), and what scale costs;
    with local chains the title says so and the hops are the critical path's."""
    def mp(r: SwarmRow, k: str) -> str:
        return f"{r.median[k]:.1f} / {r.p95[k]:.1f}"

    steps = sorted({r.steps for r in rows})
    viewed = any(r.view_pairs for r in rows)
    chain, hops = ("", "") if chains == "single" else (
        f", `--chains {chains}`", "; chain hops = the critical path of a step's decisions in robots (median)")
    lines = [f"`swarm bench --swarm` ({algorithm}{chain}, `{map_spec}`, {', '.join(map(str, steps))} steps; ms median "
             "/ p95 per step; the phases are the slowest robot's; CPU = the whole process tree per step; "
             f"rx = received per robot per step{hops})", "",
             "| robots | up and ready | swarm step | sense | exchange | decision chain | move | in-process step | "
             "CPU per step (cores busy) | chain hops | chain per hop | robot peak RSS max / median | rx bytes / msgs | "
             "same paths as `sim` | --insecure step (security costs) |" + (" live view step (viewer costs) |" if viewed else ""),
             "|" + "---|" * (16 if viewed else 15)]
    for r in rows:
        same = "yes" if r.identical else ("failed: " + r.failed if r.failed else "no")
        lines.append(f"| {r.robots} | {r.startup_s:.2f} s | {mp(r, 'step_ms')} | {mp(r, 'sense')} | "
                     f"{mp(r, 'exchange')} | {mp(r, 'chain_ms')} | {mp(r, 'move_ms')} | {r.sim_step_ms:.2f} | "
                     f"{r.cpu_ms_per_step:.1f} ms ({cores_text(r)}) | {r.hops:g} | {r.chain_ms_per_hop:.2f} ms | "
                     f"{r.rss_max_mb:.0f} / {r.rss_median_mb:.0f} MB | {rx_text(r).replace('/', ' / ')} | {same} | "
                     f"{security_text(r)} |" + (f" {viewer_text(r)} |" if viewed else ""))
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """`swarm bench --swarm`: every ``--swarm-robots`` size for each of ``--algorithms`` (default proposed)."""
    sizes = int_list(args.swarm_robots, "--swarm-robots")
    if any(n < 1 for n in sizes) or args.swarm_steps < 1:
        raise BenchError("--swarm-robots must be >= 1 and --swarm-steps >= 1")
    if args.swarm_pairs < 1:
        raise BenchError(f"--swarm-pairs must be >= 1, got {args.swarm_pairs}")
    if args.swarm_foxglove < 0:
        raise BenchError(f"--swarm-foxglove must be >= 0, got {args.swarm_foxglove}")
    if args.swarm_deadline is not None and not args.swarm_deadline > 0:
        raise BenchError(f"--swarm-deadline must be > 0, got {args.swarm_deadline}")
    algorithms = resolve_algorithms(args.algorithms, ["proposed"])
    require_distributed(algorithms, "--swarm")
    config = planner_config(args)
    require_local_chains(algorithms, config)
    local = config.chains != "single"
    t0 = time.perf_counter()
    for algorithm in algorithms:
        print(f"Real swarm, {algorithm}{', --chains ' + config.chains if local else ''}, {args.swarm_map}, "
              f"{args.swarm_steps} steps; ms median/p95 per step (slowest robot per phase); in-process = `swarm sim` "
              "step on the same scenario" + ("; hops = the critical path per step (median)" if local else ""))
        print(HEADER)
        run_swarm_bench(tuple(sizes), args.swarm_steps, algorithm, out_dir(Path(args.out), algorithm, config),
                        map_spec=args.swarm_map, config=config, record=args.swarm_record,
                        deadline_s=args.swarm_deadline, security=args.swarm_security, pairs=args.swarm_pairs,
                        view_pairs=args.swarm_foxglove, view_client=args.swarm_foxglove_client)
    where = "<algorithm>" + (f"-{config.chains}" if local else "")
    print(f"wrote {Path(args.out)}/{where}/swarm.csv, swarm.json, swarm.md; {time.perf_counter() - t0:.1f} s")
    return 0
