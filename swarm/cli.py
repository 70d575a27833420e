"""`swarm`: the command line, its parser and the table of the commands' handlers.

Building the parser imports no handler: each command's module is imported only when the command
runs, so a robot process started as `python -m swarm.cli robot` imports what a robot runs and
nothing else. Every user mistake ends in one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence

from swarm import __version__
from swarm.planners import ALGORITHMS, DISTRIBUTED
from swarm.planners.config import OptionError, add_algorithm_arguments
from world.scenario import DEFAULT_MAP

FOXGLOVE_DEFAULT = "127.0.0.1:8765"  # where a Foxglove WebSocket server listens unless told (the app's default)
FOXGLOVE_FPS = 5.0  # the live view's frame rate unless told (swarm.net.viewer.FPS)

EXIT_USAGE = 2

#: command -> "module:function" of its handler. Resolving it with importlib when the command runs
#: is the one deliberate lazy import of the CLI: a process imports only its own command's module
#: (a robot no mcap, numba or matplotlib), and a broken optional module breaks only its command.
COMMANDS: dict[str, str] = {
    "sim": "tools.commands.sim:run",
    "launch": "tools.commands.launch:run",
    "rogue": "swarm.net.commands.rogue:run",
    "record": "swarm.net.commands.record:run",
    "view": "swarm.net.commands.view:run",
    "world": "swarm.net.commands.world:run",
    "robot": "swarm.net.commands.robot:run",
    "router": "swarm.net.commands.router:run",
    "credentials": "swarm.net.commands.credentials:run",
    "replay": "tools.commands.replay:run",
    "recover": "tools.commands.recover:run",
    "analyse": "tools.analyse:run",
    "export": "tools.commands.export:run",
    "bench": "tools.bench:run",
}


class Parser(argparse.ArgumentParser):
    """argparse, but errors are one line (no usage dump) and exit with code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def add_scenario_arguments(p: argparse.ArgumentParser, algorithms: Sequence[str] = ALGORITHMS) -> None:
    """The scenario options of both `sim` and `launch` (``algorithms``: those the command runs)."""
    g = p.add_argument_group("scenario")
    g.add_argument("--map", default=DEFAULT_MAP, metavar="PATH|random:WxH[:seed=S]",
                   help=f"a MovingAI .map file or a generated map (default {DEFAULT_MAP}, the paper's 20x20 setting)")
    g.add_argument("--robots", type=int, default=None, metavar="N", help="number of robots (default 4, or as many as --starts)")
    g.add_argument("--steps", type=int, default=None, metavar="K", help="step budget (default: the paper's 45 per 400 cells)")
    g.add_argument("--seed", type=int, default=0, metavar="S", help="seed of starts, targets and every tie-break (default 0)")
    g.add_argument("--algorithm", default="proposed", metavar="NAME",
                   help=f"one of {', '.join(algorithms)} (default proposed)")
    g.add_argument("--starts", default=None, metavar='"r,c;r,c;..."',
                   help="start cells (row, col), zero-based; robot ids follow this order (default: seeded random free cells; "
                        "the paper's cells on the default map)")
    g.add_argument("--targets", type=int, default=None, metavar="T", help="number of targets (default 60 on 20x20, else 50)")
    g.add_argument("--json", default=None, metavar="OUT", help="write the run result (binswarm.run/1) to OUT")


CREDENTIALS_HELP = ("directory of the run's credentials: ca.pem and this process's ROLE.pem and ROLE.key "
                    "(`swarm credentials issue`); read from files only, never from the command line or the "
                    "environment. Needed for tls/ endpoints")


def add_bus_arguments(p: argparse.ArgumentParser, run_help: str = "run id") -> None:
    """--connect, --run and --credentials, for the processes that join a run's bus."""
    p.add_argument("--connect", action="append", required=True, metavar="tls/HOST:PORT",
                   help="router endpoint (tcp/HOST:PORT for an --insecure run)")
    p.add_argument("--run", required=True, help=run_help)
    p.add_argument("--credentials", default=None, metavar="DIR", help=CREDENTIALS_HELP)


def build_parser() -> Parser:
    """Every command's options and help; cheap, since it imports none of their handlers."""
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
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="write Fig. 5: BIN activity and trajectories (.png, .pdf or .svg)")
    p.add_argument("--no-files", action="store_true", help="write nothing unless --json/--plot ask for it")

    p = sub.add_parser("launch", help="run the real swarm: a router, a world process and one process per robot",
                       description="The supervisor: hosts an embedded Zenoh router on a free loopback port, starts "
                                   "the world and N robot processes, shows progress, and stops everything on exit. "
                                   "Paths are identical to `swarm sim` with the same options.")
    add_scenario_arguments(p, DISTRIBUTED)
    add_algorithm_arguments(p)
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="write Fig. 5: BIN activity and trajectories (.png, .pdf or .svg)")
    p.add_argument("--no-files", action="store_true", help="write nothing unless --json/--plot ask for it")
    p.add_argument("--listen", default=None, metavar="tls/IP:PORT",
                   help="router endpoint (default: tls/127.0.0.1 on a free port; tcp/ with --insecure); another "
                        "address lets robots on other machines join (with --credentials)")
    p.add_argument("--external-robots", action="store_true",
                   help="start no robots: wait for `swarm robot --credentials DIR --connect tls/HOST:PORT --run RUN "
                        "--id K` from anywhere")
    g = p.add_argument_group("security (default: mutual TLS, access control and signed messages, on loopback too)")
    g.add_argument("--credentials", default=None, metavar="DIR",
                   help="the CA made by `swarm credentials init DIR` (multi-host: robots elsewhere hold certificates "
                        "it issued); default: a fresh CA for this run only, in memory")
    g.add_argument("--keep-credentials", default=None, metavar="DIR",
                   help="write the run's certificates and keys into DIR and keep them (default: a private temporary "
                        "directory, removed at the end)")
    g.add_argument("--insecure", action="store_true",
                   help="plain TCP, no access control, no signatures: anyone who reaches the port can read and "
                        "steer the run (for measuring what security costs)")
    p.add_argument("--run", default=None, metavar="RUN", help="run id (default: time + random suffix)")
    p.add_argument("--deadline", type=float, default=None, metavar="S",
                   help="the least per-step deadline in seconds (default 1; 2 for binswarm, whose re-planning "
                        "steps take longer); the world waits 4x the recent median step when that is longer, up to "
                        "8 deadlines, and a robot that misses it stays for that step; a quarter of it is when a "
                        "robot whose token is late first asks where the decision chain is")
    p.add_argument("--join-timeout", type=float, default=60.0, metavar="S",
                   help="how long the world waits for all robots to join (default 60)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--record", default=None, metavar="PATH",
                   help="record all bus traffic to this MCAP file (default: recordings/<run-id>.mcap)")
    p.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--foxglove", nargs="?", const=FOXGLOVE_DEFAULT, default=None, metavar="[HOST:]PORT",
                   help=f"watch the run live in Foxglove: a WebSocket server on HOST:PORT (default {FOXGLOVE_DEFAULT}; "
                        "open it in the app with Open connection > Foxglove WebSocket, and the layout "
                        "tools/foxglove/layout.json); fed by a viewer process that only subscribes")
    p.add_argument("--foxglove-fps", type=float, default=FOXGLOVE_FPS, metavar="N",
                   help=f"the live view draws at most N steps a second (default {FOXGLOVE_FPS:g}; the steps between "
                        "still count in its coverage, BIN and trails; the recording and its export have every step)")
    p.add_argument("--fault", action="append", metavar="SPEC",
                   help="inject a fault (repeatable): kill:robotK@STEP, stop:robotK@STEP:DURs, restart:robotK@STEP, "
                        "kill:world@STEP, kill:recorder@STEP, garbage:KEY|all@STEP, drop:vbin:P, delay:vbin:MS")

    p = sub.add_parser("rogue", help="(fault injection) a hostile client flooding a run with garbage",
                       description="A hostile client: on every step event it floods the run's keys with garbage, "
                                   "spoofs and oversized payloads. `swarm launch --fault garbage:KEY|all@STEP` starts "
                                   "it; in a secured run its certificate admits it but grants it no key.")
    add_bus_arguments(p)
    p.add_argument("--robots", type=int, default=None, metavar="N", help="robots in the run (default: ask the world)")
    p.add_argument("--key", default="all", help="key expression under the run (e.g. robot/1/obs), or all")
    p.add_argument("--from-step", type=int, default=0, metavar="S", help="start flooding at step S")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until killed)")

    p = sub.add_parser("record", help="(started by launch) record a run's bus traffic to MCAP",
                       description="The recorder of a run: subscribes to every key of the run and its liveliness "
                                   "tokens and writes them to MCAP (layout: swarm/net/recording_format.py), with the "
                                   "run's metadata and certificates. `swarm launch` starts it (and restarts it into a "
                                   "new segment if it dies); it only subscribes.")
    add_bus_arguments(p)
    p.add_argument("--out", required=True, metavar="PATH", help="MCAP file to write")
    p.add_argument("--map", default=None, help="map spec, attached to the recording")
    p.add_argument("--meta", default="", help="run metadata as a JSON object of strings")

    p = sub.add_parser("view", help="(started by launch --foxglove) serve a run live to Foxglove",
                       description="The live viewer of a run: subscribes to its steps, moves, tokens, results and "
                                   "liveliness (nothing else, and never publishes) and serves what Foxglove draws of "
                                   "them (swarm/net/scene.py) on a Foxglove WebSocket server. `swarm launch --foxglove` "
                                   "starts it.")
    add_bus_arguments(p)
    p.add_argument("--foxglove", default=FOXGLOVE_DEFAULT, metavar="[HOST:]PORT",
                   help=f"where the WebSocket server listens (default {FOXGLOVE_DEFAULT})")
    p.add_argument("--fps", type=float, default=FOXGLOVE_FPS, metavar="N",
                   help=f"steps drawn a second at most (default {FOXGLOVE_FPS:g})")
    p.add_argument("--map", required=True, help="the run's map spec")
    p.add_argument("--meta", default="", help="run metadata as a JSON object of strings")

    p = sub.add_parser("world", help="(started by launch) the world process: ground truth, sensing, arbitration",
                       description="The world process of a run: owns the ground truth, serves sensing, arbitrates "
                                   "moves and announces steps. `swarm launch` starts it with the run's metadata.")
    add_bus_arguments(p)
    p.add_argument("--meta", required=True, metavar="JSON",
                   help="the run's description (map, robots, steps, seed, starts, targets, algorithm, params)")
    p.add_argument("--deadline", type=float, default=30.0, metavar="S", help="per-step deadline (s)")
    p.add_argument("--join-timeout", type=float, default=60.0, metavar="S", help="wait for robots (s)")
    p.add_argument("--snapshot", default=None, metavar="PATH", help="write the world's state here after every step")
    p.add_argument("--resume", action="store_true", help="resume from --snapshot (a restarted world)")

    p = sub.add_parser("robot", help="one robot process; join a run from any host",
                       description="One robot: its own map and BIN copy; senses through the world, exchanges "
                                   "observations and the decision token with its peers over Zenoh. A secured run's "
                                   "robot reads its credentials from --credentials DIR (ca.pem, robotK.pem, "
                                   "robotK.key, from `swarm credentials issue`), never from the command line or "
                                   "the environment; an --insecure run's takes a tcp/ endpoint and none.")
    add_bus_arguments(p, "run id (printed by `swarm launch --external-robots`)")
    p.add_argument("--id", type=int, required=True, metavar="K", help="robot id, 0..N-1")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S", help="give up after waiting this long (s)")
    p.add_argument("--drop-token", type=float, default=0.0, metavar="P", help="fault injection: lose each token with probability P")
    p.add_argument("--delay-token", type=float, default=0.0, metavar="MS", help="fault injection: delay each token by MS")

    p = sub.add_parser("router", help="a Zenoh router relay for the robots of another host",
                       description="A relay router for one host of a multi-host swarm: the robots of this host "
                                   "connect to it, it connects to the run's main router (Zenoh's own routing), and "
                                   "its access control holds each robot to its own keys where it connects.")
    p.add_argument("--credentials", required=True, metavar="DIR",
                   help="ca.pem, router.pem and router.key (`swarm credentials issue DIR --role router --host IP`)")
    p.add_argument("--listen", required=True, metavar="tls/IP:PORT", help="where this host's robots connect")
    p.add_argument("--connect", action="append", required=True, metavar="tls/HOST:PORT", help="the main router")
    p.add_argument("--run", default="*", metavar="RUN", help="admit only this run's keys (default: any run)")
    p.add_argument("--robots", type=int, default=256, metavar="N",
                   help="robot ids 0..N-1 that may connect here (default 256)")

    p = sub.add_parser("credentials", help="make a CA and certificates for a multi-host swarm",
                       description="`init DIR` makes a certificate authority in DIR (ca.pem public, ca.key private, "
                                   "mode 0600 in a 0700 directory); `issue DIR --role ROLE` makes ROLE.pem and "
                                   "ROLE.key in DIR (or --out), to copy to the host that runs ROLE.")
    csub = p.add_subparsers(dest="action", metavar="ACTION", parser_class=Parser, required=True)
    c = csub.add_parser("init", help="make a CA in DIR")
    c.add_argument("dir", metavar="DIR")
    c.add_argument("--force", action="store_true", help="replace a CA already in DIR")
    c = csub.add_parser("issue", help="issue ROLE's certificate and key from the CA in DIR")
    c.add_argument("dir", metavar="DIR")
    c.add_argument("--role", required=True, metavar="ROLE", help="robotK, router, world, recorder or viewer")
    c.add_argument("--host", action="append", default=[], metavar="IP|NAME",
                   help="an address a listening process (a router) is reached at (repeatable)")
    c.add_argument("--out", default=None, metavar="DIR2", help="write the certificate and key there (default DIR)")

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
    p.add_argument("--foxglove", nargs="?", const=FOXGLOVE_DEFAULT, default=None, metavar="[HOST:]PORT",
                   help=f"serve the recording to Foxglove instead, with its playback controls (play, pause, seek, "
                        f"speed), on a WebSocket server at HOST:PORT (default {FOXGLOVE_DEFAULT}) until Ctrl-C")

    p = sub.add_parser("recover", help="rewrite a truncated recording into a finished, indexed one",
                       description="Rewrite a recording whose recorder was killed (no footer or index, a torn last "
                                   "chunk) into a finished, indexed MCAP file with everything before the tear; "
                                   "`analyse`, `replay` and `export` read the torn file as it is, too.")
    p.add_argument("file", metavar="FILE", help="the truncated .mcap")
    p.add_argument("out", metavar="OUT", help="the finished .mcap to write")

    p = sub.add_parser("analyse", help="recompute a run's results, timing and bus statistics from its recording",
                       description="Read a recording (finished, truncated, or in segments) and recompute from it "
                                   "alone: paths, coverage curve, Cov/Suc, per-robot distance/turns/revisits, "
                                   "per-step timing, message counts and bytes per key, gaps and duplicates per "
                                   "sender. --json, --plots, --compare.")
    p.add_argument("file", metavar="FILE", help="an MCAP recording (finished or truncated; run.1.mcap ... follow)")
    p.add_argument("--json", default=None, metavar="OUT", help="write the analysis (binswarm.analysis/1) to OUT")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="write trajectories.png, coverage.png, bin_step<K>.png, latency.png (and compare_*.png)")
    p.add_argument("--at", default=None, metavar="K,K", help="steps of the BIN heatmaps (default: 10 and the last step)")
    p.add_argument("--compare", default=None, metavar="FILE2", help="put a second recording side by side")

    p = sub.add_parser("export", help="write a Foxglove-ready MCAP (grids, robots, paths, events) from a recording",
                       description="Export a recording for the Foxglove app: foxglove.Grid for the map, coverage "
                                   "and the BIN; foxglove.SceneUpdate for robots, trails and planned paths; "
                                   "foxglove.Log for events.")
    p.add_argument("file", metavar="FILE", help="a binswarm .mcap recording (truncated ones too)")
    p.add_argument("--foxglove", required=True, metavar="OUT.mcap",
                   help="write map, coverage, BIN/VBIN grids, robots (with their planned paths and, for binswarm, "
                        "the routes of its plan) and events with foxglove.* schemas (JSON) for the Foxglove app")

    from tools import bench

    p = sub.add_parser("bench", help="reproduce the paper's Tables III and IV (and --timing, --swarm, --faults, "
                                     "--sight)",
                       description="Reproduce Tables III and IV over seeded generated maps, every algorithm on the "
                                   "same instances, with the paper's numbers beside ours; or --timing, --swarm, "
                                   "--faults, --sight.")
    bench.add_arguments(p)
    return parser


def handler(command: str) -> Callable[[argparse.Namespace], int]:
    """The function that runs ``command``, its module imported now (see COMMANDS)."""
    module, _, function = COMMANDS[command].partition(":")
    return getattr(importlib.import_module(module), function)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a one-line usage error
        return int(e.code or 0)
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2), format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("zenoh").setLevel(logging.ERROR)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(handler(args.command)(args) or 0)
    except OptionError as e:  # every handler's usage error (they live below the CLI)
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"swarm {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
