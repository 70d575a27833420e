"""`swarm`: the command line. Every user mistake ends in one line on stderr and exit code 2."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from swarm import __version__

log = logging.getLogger("swarm")

EXIT_USAGE = 2


class UsageError(Exception):
    """A problem with what the user asked for; its message is printed as one line."""


class Parser(argparse.ArgumentParser):
    """argparse, but errors are one line (no usage dump) and exit with code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """The options SPEC §6 fixes for both `sim` and `launch`, plus the algorithm's parameters."""
    from swarm.planners import ALGORITHMS
    from world.scenario import DEFAULT_MAP

    g = p.add_argument_group("scenario (SPEC §6)")
    g.add_argument("--map", default=DEFAULT_MAP, metavar="PATH|random:WxH[:seed=S]",
                   help=f"a MovingAI .map file or a generated map (default {DEFAULT_MAP}, the paper's 20x20 setting)")
    g.add_argument("--robots", type=int, default=None, metavar="N", help="number of robots (default 4, or as many as --starts)")
    g.add_argument("--steps", type=int, default=None, metavar="K", help="step budget (default: the paper's 45 per 400 cells)")
    g.add_argument("--seed", type=int, default=0, metavar="S", help="seed of starts, targets and every tie-break (default 0)")
    g.add_argument("--algorithm", default="proposed", metavar="NAME",
                   help=f"one of {', '.join(ALGORITHMS)} (default proposed)")
    g.add_argument("--starts", default=None, metavar='"r,c;r,c;..."',
                   help="start cells (row, col), zero-based; robot ids follow this order (default: seeded random free cells; "
                        "the paper's cells on the default map)")
    g.add_argument("--targets", type=int, default=None, metavar="T", help="number of targets (default 60 on 20x20, else 50)")
    g.add_argument("--json", default=None, metavar="OUT", help="write the run result (binswarm.run/1) to OUT")


def add_algorithm_arguments(p: argparse.ArgumentParser) -> None:
    """The algorithm's parameters; defaults come from the core's dataclasses (one source)."""
    from swarm.core.bin import BinParams
    from swarm.core.dmpc import DmpcParams

    b, d = BinParams(), DmpcParams()
    a = p.add_argument_group("algorithm parameters")
    a.add_argument("--horizon", type=int, default=d.horizon, metavar="L", help=f"DMPC look-ahead L (default {d.horizon}; 8^L sequences)")
    a.add_argument("--beta1", type=float, default=d.beta1, help=f"weight of the activity gain J1 (default {d.beta1})")
    a.add_argument("--beta2", type=float, default=d.beta2, help=f"weight of the turn cost J2 (default {d.beta2})")
    a.add_argument("--bin-time", type=float, default=b.time, metavar="T",
                   help=f"BIN time integrated per robot step (default {b.time:g} = {b.time * b.A:g}/A)")
    a.add_argument("--bin-substeps", type=int, default=b.substeps, metavar="N", help=f"sub-steps per robot step (default {b.substeps})")
    a.add_argument("--bin-scheme", choices=("exact", "euler"), default=b.scheme,
                   help="exact: solution of eq. (4) with frozen neighbour input (stays in [-D,B]); euler: forward Euler")
    a.add_argument("--set", action="append", default=[], metavar="PLANNER.KEY=VALUE", dest="planner_options",
                   help="a planner's knob, repeatable, e.g. binswarm.replan_every=10 or frontier.beta=0.3 "
                        "(the fields of each planner's Params dataclass in swarm/planners/)")


def planner_config(args: argparse.Namespace):
    from swarm.core.bin import BinParams
    from swarm.core.dmpc import DmpcParams
    from swarm.planners import PlannerConfig

    try:
        bin_params = BinParams(time=args.bin_time, substeps=args.bin_substeps, scheme=args.bin_scheme)
        dmpc = DmpcParams(horizon=args.horizon, beta1=args.beta1, beta2=args.beta2, q_max=bin_params.B)
    except ValueError as e:
        raise UsageError(str(e)) from None
    config = PlannerConfig(bin=bin_params, dmpc=dmpc, options=planner_options(getattr(args, "planner_options", [])))
    for name in config.options:
        check_planner_options(name, config)
    return config


def planner_options(items: list[str]) -> dict[str, dict]:
    """``--set PLANNER.KEY=VALUE`` items as PlannerConfig.options; a VALUE is read as JSON when it
    parses (10, 0.3, true, "text"), else taken as text."""
    from swarm.planners import REGISTRY

    out: dict[str, dict] = {}
    for item in items:
        name, _, rest = item.partition(".")
        key, eq, text = rest.partition("=")
        if not (name and key and eq):
            raise UsageError(f"--set {item!r}: expected PLANNER.KEY=VALUE, e.g. binswarm.replan_every=10")
        if name not in REGISTRY:
            raise UsageError(f"--set {item!r}: unknown planner {name!r}: choose one of {', '.join(REGISTRY)}")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        out.setdefault(name, {})[key] = value
    return out


def check_planner_options(name: str, config) -> None:
    """Build the planner once so a bad knob is a one-line error before anything runs."""
    from swarm.planners import make_planner

    try:
        make_planner(name, config)
    except (ValueError, TypeError) as e:
        raise UsageError(f"--set: {e}") from None


def scenario_from(args: argparse.Namespace):
    """Resolve the scenario options, turning every input problem into a UsageError."""
    from swarm.planners import UnknownAlgorithm, planner_class
    from world.scenario import ScenarioError, build_scenario
    from world.maps import MapError

    try:
        planner_class(args.algorithm)
        return build_scenario(args.map, args.robots, args.steps, args.seed, args.starts, args.targets)
    except (ScenarioError, MapError, UnknownAlgorithm) as e:
        raise UsageError(str(e)) from None


def cmd_sim(args: argparse.Namespace) -> int:
    from swarm.sim import simulate

    scenario = scenario_from(args)
    config = planner_config(args)
    json_out, plot_out = args.json, args.plot
    if json_out is None and plot_out is None and not args.no_files:
        json_out, plot_out = "out/sim/run.json", "out/sim/fig5.png"
    snapshots = {0, min(10, scenario.steps), scenario.steps}
    out = simulate(scenario, args.algorithm, config, snapshot_steps=snapshots)
    print(out.result.summary())
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        out.result.write(json_out)
        print(f"run result: {json_out}")
    if plot_out:
        from tools.plots import plot_fig5

        plot_fig5(scenario.grid.obstacles, out.result.path_arrays(), out.bin_snapshots, plot_out,
                  scenario.targets, out.result.summary())
        print(f"plot: {plot_out}")
    return 0


ALGORITHM_OPTIONS = ("--horizon", "--beta1", "--beta2", "--bin-time", "--bin-substeps", "--bin-scheme")


def algorithm_argv(args: argparse.Namespace) -> list[str]:
    """The algorithm parameters as options again, to hand to the world process."""
    out: list[str] = []
    for opt in ALGORITHM_OPTIONS:
        out += [opt, str(getattr(args, opt[2:].replace("-", "_")))]
    for item in getattr(args, "planner_options", []):
        out += ["--set", item]
    return out


def add_bus_arguments(p: argparse.ArgumentParser, run_help: str = "run id") -> None:
    """--connect and --run, for the processes that join a run's bus."""
    p.add_argument("--connect", action="append", required=True, metavar="tcp/HOST:PORT", help="router endpoint")
    p.add_argument("--run", required=True, help=run_help)


def endpoints(values: list[str] | None, what: str) -> list[str]:
    from swarm.net.supervisor import parse_endpoint

    for v in values or []:
        try:
            parse_endpoint(v)
        except ValueError as e:
            raise UsageError(f"{what}: {e}") from None
    return list(values or [])


def check_run_id(run: str) -> str:
    from swarm.net.protocol import RUN_ID

    if not RUN_ID.match(run):
        raise UsageError(f"--run {run!r}: use 1-64 letters, digits, '-' or '_'")
    return run


def cmd_launch(args: argparse.Namespace) -> int:
    from swarm.planners import planner_class
    from swarm.net.supervisor import (LaunchError, Supervisor, Terminated, install_signal_handlers, new_run_id,
                                  run_metadata, write_result)

    scenario = scenario_from(args)
    config = planner_config(args)  # validate parameters before anything starts
    if not planner_class(args.algorithm).distributed:
        raise UsageError(f"--algorithm {args.algorithm} reads the ground truth: it runs in `swarm sim` only")
    if args.listen:
        endpoints([args.listen], "--listen")
    if args.external_robots and not args.listen:
        raise UsageError("--external-robots needs --listen tcp/IP:PORT so that robots can reach the router")
    from swarm.net.faults import FaultSpecError, parse_fault

    try:
        faults = [parse_fault(f, scenario.robots) for f in args.fault or []]
    except FaultSpecError as e:
        raise UsageError(str(e)) from None
    if args.deadline is not None and args.deadline <= 0:
        raise UsageError(f"--deadline must be > 0, got {args.deadline}")
    run_id = check_run_id(args.run) if args.run else new_run_id()
    record = None if args.no_record else (args.record or f"recordings/{run_id}.mcap")
    sup = Supervisor(scenario, args.algorithm, algorithm_argv(args), args.listen, args.external_robots, run_id,
                     deadline_s=args.deadline, join_timeout_s=args.join_timeout,
                     progress=sys.stderr.isatty() and not args.quiet, record=record,
                     record_meta=run_metadata(run_id, scenario, args.algorithm, config), faults=faults)
    install_signal_handlers()
    try:
        result = sup.run()
    except LaunchError as e:
        print(f"swarm launch: failed: {e}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, Terminated) as e:
        print(f"swarm launch: stopped ({e or 'SIGINT'}); all processes ended", file=sys.stderr)
        return 130
    print(result.summary())
    if record:
        print(f"recording: {record}")
    json_out = args.json or (None if args.no_files else f"out/launch/{run_id}.json")
    if json_out:
        write_result(result, json_out)
        print(f"run result: {json_out}")
    if args.plot or (not args.no_files and args.json is None):
        from tools.plots import plot_fig5

        from swarm.sim import bin_snapshots_from_paths

        plot_out = args.plot or f"out/launch/{run_id}.png"
        snapshots = bin_snapshots_from_paths(scenario.grid.obstacles, result.path_arrays(), planner_config(args),
                                             {min(10, scenario.steps), scenario.steps})
        plot_fig5(scenario.grid.obstacles, result.path_arrays(), snapshots, plot_out, scenario.targets, result.summary())
        print(f"plot: {plot_out}")
    if sup.ready_at is not None:
        log.info("swarm up and ready in %.2f s", sup.ready_at - sup.started_at)
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    from swarm.net import recorder

    return recorder.main(endpoints(args.connect, "--connect"), check_run_id(args.run), args.out, args.meta, args.map)


def cmd_replay(args: argparse.Namespace) -> int:
    from tools import replay
    from tools.recording import RecordingError

    if args.speed < 0:
        raise UsageError(f"--speed must be >= 0, got {args.speed}")
    if args.listen:
        endpoints([args.listen], "--listen")
    try:
        rec = replay.load(args.file)
        if args.verify:
            v = replay.verify(rec)
            for m in v.mismatches[:20]:
                print(f"mismatch: {m}")
            verdict = ("all match" if v.ok else f"{len(v.mismatches)} mismatches" if v.mismatches
                       else "nothing to verify (no complete step recorded)")
            tail = "" if v.unverified_tail is None else f" (truncated: steps from {v.unverified_tail} on not recorded whole)"
            n_skip = len(v.skipped)
            skipped = f" ({n_skip} turn{'s' if n_skip != 1 else ''} of robots that made no move gone around)" if n_skip else ""
            print(f"{args.file}: {v.decisions} decisions and {v.tokens} tokens re-run with the core: "
                  f"{verdict}{skipped}{tail}")
            return 0 if v.ok else 1
        sent = replay.publish(rec, args.speed, args.listen, args.wait)
    except RecordingError as e:
        raise UsageError(str(e)) from None
    print(f"{args.file}: re-published {sent} samples of run {rec.run}")
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from tools.recording import RecordingError
    from tools.recover import recover

    try:
        r = recover(args.file, args.out)
    except (RecordingError, ValueError) as e:
        raise UsageError(str(e)) from None
    state = "was truncated" if r.was_truncated else "was already finished"
    print(f"{args.out}: {r.messages} messages rewritten, indexed ({args.file} {state})")
    return 0


def cmd_rogue(args: argparse.Namespace) -> int:
    from swarm.net import rogue

    return rogue.main(endpoints(args.connect, "--connect"), check_run_id(args.run), args.key, args.from_step,
                      args.seconds)


def cmd_world(args: argparse.Namespace) -> int:
    from swarm.net import world as process

    scenario = scenario_from(args)
    return process.main(endpoints(args.connect, "--connect"), check_run_id(args.run), scenario, args.algorithm,
                        planner_config(args), args.deadline, args.join_timeout, args.snapshot, args.resume)


def cmd_robot(args: argparse.Namespace) -> int:
    from swarm.net import robot

    if args.id < 0:
        raise UsageError(f"--id must be >= 0, got {args.id}")
    if not 0 <= args.drop_token <= 1 or args.delay_token < 0:
        raise UsageError("--drop-token must be in [0, 1] and --delay-token >= 0")
    try:
        return robot.main(endpoints(args.connect, "--connect"), check_run_id(args.run), args.id, args.timeout,
                          robot.Faults(args.drop_token, args.delay_token))
    except robot.RobotError as e:
        print(f"swarm robot: {e}", file=sys.stderr)
        return 1


def build_parser() -> Parser:
    parser = Parser(prog="swarm", description=(
        "binswarm: cooperative multi-robot area-coverage search in unknown environments "
        "(BIN + DMPC + VBIN passing), in-process or as a real Zenoh swarm."))
    parser.add_argument("--version", action="version", version=f"binswarm {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    p = sub.add_parser("sim", help="run one scenario in-process (lockstep), the reference for every swarm run",
                       description="Run one scenario in one process. Prints a one-line summary; writes the run "
                                   "result JSON and the paper's Fig. 5 (out/sim/ unless --json/--plot/--no-files).")
    add_scenario_arguments(p)
    add_algorithm_arguments(p)
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write Fig. 5: BIN activity and trajectories")
    p.add_argument("--no-files", action="store_true", help="write nothing unless --json/--plot ask for it")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("launch", help="run the real swarm: a router, a world process and one process per robot",
                       description="The supervisor: hosts an embedded Zenoh router on a free loopback port, starts "
                                   "the world and N robot processes, shows progress, and stops everything on exit. "
                                   "Paths are identical to `swarm sim` with the same options.")
    add_scenario_arguments(p)
    add_algorithm_arguments(p)
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write the trajectories plot")
    p.add_argument("--no-files", action="store_true", help="write nothing unless --json/--plot ask for it")
    p.add_argument("--listen", default=None, metavar="tcp/IP:PORT",
                   help="router endpoint (default: tcp/127.0.0.1 on a free port); another address lets robots on "
                        "other machines join")
    p.add_argument("--external-robots", action="store_true",
                   help="start no robots: wait for `swarm robot --connect ... --run RUN --id K` from anywhere")
    p.add_argument("--run", default=None, metavar="RUN", help="run id (default: time + random suffix)")
    p.add_argument("--deadline", type=float, default=None, metavar="S",
                   help="per-step deadline in seconds (default 1; 2 for binswarm, whose re-planning steps take up "
                        "to ~40 ms): a robot that misses it stays for that step, and a quarter of it is "
                        "how long a robot waits for a silent peer before going around it")
    p.add_argument("--join-timeout", type=float, default=60.0, metavar="S",
                   help="how long the world waits for all robots to join (default 60)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--record", default=None, metavar="PATH",
                   help="record all bus traffic to this MCAP file (default: recordings/<run-id>.mcap)")
    p.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--fault", action="append", metavar="SPEC",
                   help="inject a fault (repeatable): kill:robotK@STEP, stop:robotK@STEP:DURs, restart:robotK@STEP, "
                        "kill:world@STEP, kill:recorder@STEP, garbage:KEY|all@STEP, drop:vbin:P, delay:vbin:MS")
    p.set_defaults(func=cmd_launch)

    p = sub.add_parser("rogue", help="(fault injection) a hostile client flooding a run with garbage")
    add_bus_arguments(p)
    p.add_argument("--key", default="all", help="key expression under the run (e.g. robot/1/obs), or all")
    p.add_argument("--from-step", type=int, default=0, metavar="S", help="start flooding at step S")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until killed)")
    p.set_defaults(func=cmd_rogue)

    p = sub.add_parser("record", help="(started by launch) record a run's bus traffic to MCAP")
    add_bus_arguments(p)
    p.add_argument("--out", required=True, metavar="PATH", help="MCAP file to write")
    p.add_argument("--map", default=None, help="map spec, attached to the recording")
    p.add_argument("--meta", default="", help="run metadata as a JSON object of strings")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("world", help="(started by launch) the world process: ground truth, sensing, arbitration")
    add_scenario_arguments(p)
    add_algorithm_arguments(p)
    add_bus_arguments(p)
    p.add_argument("--deadline", type=float, default=30.0, metavar="S", help="per-step deadline (s)")
    p.add_argument("--join-timeout", type=float, default=60.0, metavar="S", help="wait for robots (s)")
    p.add_argument("--snapshot", default=None, metavar="PATH", help="write the world's state here after every step")
    p.add_argument("--resume", action="store_true", help="resume from --snapshot (a restarted world)")
    p.set_defaults(func=cmd_world)

    p = sub.add_parser("robot", help="one robot process; join a run from any host",
                       description="One robot: its own map and BIN copy; senses through the world, exchanges "
                                   "observations and the decision token with its peers over Zenoh.")
    add_bus_arguments(p, "run id (printed by `swarm launch --external-robots`)")
    p.add_argument("--id", type=int, required=True, metavar="K", help="robot id, 0..N-1")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S", help="give up after waiting this long (s)")
    p.add_argument("--drop-token", type=float, default=0.0, metavar="P", help="fault injection: lose each token with probability P")
    p.add_argument("--delay-token", type=float, default=0.0, metavar="MS", help="fault injection: delay each token by MS")
    p.set_defaults(func=cmd_robot)

    p = sub.add_parser("replay", help="re-publish a recording on a fresh bus, or --verify its decisions",
                       description="Re-publish a recorded run through a router of its own (a live subscriber sees "
                                   "the run again), or --verify: re-run every robot's decision from the recorded "
                                   "inputs with the core and check every recorded move and token (exit 0 only if "
                                   "all match).")
    p.add_argument("file", metavar="FILE", help="a .mcap recording (truncated ones too)")
    p.add_argument("--verify", action="store_true", help="re-run the decisions instead of publishing")
    p.add_argument("--speed", type=float, default=1.0, metavar="X", help="time scale (default 1; 0 = as fast as possible)")
    p.add_argument("--listen", default=None, metavar="tcp/IP:PORT", help="router endpoint (default: a free loopback port)")
    p.add_argument("--wait", type=float, default=1.0, metavar="S", help="seconds to wait for subscribers first")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("recover", help="rewrite a truncated recording into a finished, indexed one")
    p.add_argument("file", metavar="FILE", help="the truncated .mcap")
    p.add_argument("out", metavar="OUT", help="the finished .mcap to write")
    p.set_defaults(func=cmd_recover)

    from tools import analyse, export

    p = sub.add_parser("analyse", help="recompute a run's results, timing and bus statistics from its recording",
                       description="Read a recording (finished, truncated, or in segments) and recompute from it "
                                   "alone: paths, coverage curve, Cov/Suc, per-robot distance/turns/revisits, "
                                   "per-step timing, message counts and bytes per key, gaps and duplicates per "
                                   "sender. --json, --plots, --compare.")
    analyse.add_arguments(p)
    p.set_defaults(func=analyse.run)

    p = sub.add_parser("export", help="write a Foxglove-ready MCAP (grids, robots, paths, events) from a recording",
                       description="Export a recording for the Foxglove app: foxglove.Grid for the map, coverage "
                                   "and the BIN; foxglove.SceneUpdate for robots, trails and planned paths; "
                                   "foxglove.Log for events.")
    export.add_arguments(p)
    p.set_defaults(func=export.run)

    from tools.bench import tables as bench

    p = sub.add_parser("bench", help="reproduce the paper's Tables III and IV (and --timing, --swarm, --faults, "
                                     "--sight)",
                       description="Reproduce Tables III and IV over seeded generated maps, every algorithm on the "
                                   "same instances, with the paper's numbers beside ours; or --timing, --swarm, "
                                   "--faults, --sight.")
    bench.add_arguments(p)
    p.set_defaults(func=bench.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a one-line usage error
        return int(e.code or 0)
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2), format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("zenoh").setLevel(logging.ERROR)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except UsageError as e:
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"swarm {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
