"""`swarm bench`'s command line: the options, one mode at most, and the dispatch to its module.

The modes are the tables (the default: tools/bench/tables.py), ``--timing`` (timing.py),
``--swarm`` (swarm.py), ``--faults`` (faults.py) and ``--sight`` (sight.py); the tables with
``--chains local`` compare local decision chains with the single chain on their rows (chains.py). Two modes at once, or
an option of one mode given with another (``--swarm-robots 4 --faults``), is a usage error: one
line on stderr and exit code 2, never an option silently ignored. swarm/cli.py builds its `bench`
sub-parser with :func:`add_arguments` and runs :func:`run`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Sequence

from swarm.planners.config import OptionError, add_algorithm_arguments
from tools.bench import options as o
from tools.bench.options import AlgorithmUnavailable, BenchError
from tools.bench.rows import MAP_SEED_BASE

EXIT_USAGE = 2
EXIT_FAILURE = 1
EXIT_STOPPED = 130  # Ctrl-C or SIGTERM
GIVEN = "bench_given"  # the Namespace attribute listing the mode options given: {option: its modes}

TABLES, TIMING, SWARM, FAULTS, SIGHT = "tables", "timing", "swarm", "faults", "sight"
CHAINS = "chains"  # the tables' rows with --chains local: local chains against the single chain
MODE_NAMES = {TABLES: "the tables", TIMING: "--timing", SWARM: "--swarm", FAULTS: "--faults",
              SIGHT: "--sight", CHAINS: "the tables with --chains local"}


class ModeOption(argparse.Action):
    """argparse's "store" (or, with ``flag``, "store_true") for an option that belongs to some
    modes only; it also notes itself in the Namespace, so that :func:`run` can refuse it in
    another mode whatever its value."""

    def __init__(self, option_strings: list[str], dest: str, modes: tuple[str, ...] = (), flag: bool = False,
                 **kwargs: Any) -> None:
        if flag:
            kwargs.update(nargs=0, default=kwargs.get("default", False))
        super().__init__(option_strings, dest, **kwargs)
        self.modes, self.flag = modes, flag

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, True if self.flag else values)
        setattr(namespace, GIVEN, {**getattr(namespace, GIVEN, {}), option_string: self.modes})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `swarm bench` (swarm/cli.py calls this on its `bench` sub-parser)."""
    def option(group, *names: str, modes: tuple[str, ...], **kwargs: Any) -> None:
        group.add_argument(*names, action=ModeOption, modes=modes, **kwargs)

    m = parser.add_argument_group("mode (one at most; without one: the paper's tables)").add_mutually_exclusive_group()
    m.add_argument("--timing", action="store_true", help="measure decision time per robot and per swarm step")
    m.add_argument("--swarm", action="store_true",
                   help="per-step latency of the real Zenoh swarm (sense, exchange, decision chain, move) beside "
                        "the in-process step, and start-up time")
    m.add_argument("--faults", nargs="?", const="default", default=None, metavar="LIST",
                   help="run each fault (comma-separated specs; default: one of each kind) in a real swarm on "
                        "--swarm-map with 4 robots for --fault-steps steps, against a clean run")
    m.add_argument("--sight", default=None, metavar="LIST",
                   help="binswarm's steps to 100 %% when it also knows the true obstacles up to R cells beyond what "
                        "its robots sensed, for each R of LIST (0, 1, 2, ... or 'all': the whole map), against the "
                        "oracle; on the rows of --tables/--rows, --trials instances each (e.g. --sight 0,1,2,all "
                        "--rows 4:40x40)")

    g = parser.add_argument_group("tables (and --sight; with --chains local: each row with local chains against "
                                  "the single chain, out/chains.md)")
    both = (TABLES, SIGHT)
    rows = (TABLES, SIGHT, CHAINS)
    option(g, "--tables", modes=rows, default="3,4", metavar="LIST",
           help="which of the paper's tables: 3, 4 or 3,4 (default)")
    option(g, "--rows", modes=rows, default=None, metavar="LIST",
           help="only these rows: 3:N for Table III (e.g. 3:4), 4:WxH for Table IV (e.g. 4:40x20); comma-separated")
    option(g, "--trials", modes=rows, type=int, default=o.DEFAULT_TRIALS,
           help=f"trials per row (default {o.DEFAULT_TRIALS}); trial i: map random:WxH:seed={MAP_SEED_BASE}+i, "
                "seed i")
    option(g, "--jobs", modes=rows, type=int, default=None, metavar="N",
           help="worker processes (default: os.cpu_count())")
    option(g, "--extend", modes=both, type=int, default=o.EXTEND, metavar="X",
           help=f"runs go on to X times the paper's step limit for the steps-to columns (default {o.EXTEND}; "
                "Cov/Std/Suc are read at the limit)")
    option(g, "--chunk", modes=(TABLES, CHAINS), type=int, default=o.DEFAULT_CHUNK, metavar="K",
           help=f"trials per pool task (default {o.DEFAULT_CHUNK})")
    option(g, "--no-plots", modes=both, flag=True, help="skip the figures")

    t = parser.add_argument_group("--timing")
    option(t, "--timing-grids", modes=(TIMING,), default=o.DEFAULT_TIMING_GRIDS, metavar="LIST",
           help=f"WxH grids (default {o.DEFAULT_TIMING_GRIDS})")
    option(t, "--timing-robots", modes=(TIMING,), default=o.DEFAULT_TIMING_ROBOTS, metavar="LIST",
           help=f"robot counts (default {o.DEFAULT_TIMING_ROBOTS}; combos covering > half the map are skipped)")
    option(t, "--timing-steps", modes=(TIMING,), type=int, default=o.DEFAULT_TIMING_STEPS, metavar="K",
           help=f"steps per timing run (default {o.DEFAULT_TIMING_STEPS})")

    w = parser.add_argument_group("--swarm and --faults")
    option(w, "--swarm-robots", modes=(SWARM,), default=o.DEFAULT_SWARM_SIZES, metavar="LIST",
           help=f"swarm sizes (default {o.DEFAULT_SWARM_SIZES})")
    option(w, "--swarm-steps", modes=(SWARM,), type=int, default=o.DEFAULT_SWARM_STEPS, metavar="K",
           help=f"steps per swarm run (default {o.DEFAULT_SWARM_STEPS})")
    option(w, "--swarm-deadline", modes=(SWARM,), type=float, default=None, metavar="S",
           help="per-step deadline of the swarm runs (default: the planner's, as `swarm launch`)")
    option(w, "--swarm-record", modes=(SWARM,), flag=True,
           help="also run every size with the recorder on and report the recording's cost")
    option(w, "--swarm-security", modes=(SWARM,), default="both", choices=("both", "on", "off"),
           help="both (default): every size secured (mutual TLS, access control, signed messages, as `swarm launch`) "
                "and --insecure, with the difference; on / off: one of them")
    option(w, "--swarm-pairs", modes=(SWARM,), type=int, default=1, metavar="N",
           help="with --swarm-security both: N secured / --insecure pairs per size, in the order ABBA (default 1; one "
                "pair differs by as much as two runs of one mode: take a few)")
    option(w, "--swarm-foxglove", modes=(SWARM,), type=int, default=0, metavar="N",
           help="also run every size N times watched live (`launch --foxglove` and a Foxglove client subscribed to "
                "every channel), alternating with unwatched runs, and report what the live view costs (default 0: off)")
    option(w, "--swarm-foxglove-client", modes=(SWARM,), default="layout", choices=("layout", "all", "none"),
           help="what the watched runs' client subscribes to: the topics of tools/foxglove/layout.json, as the app "
                "with it open (default), every channel (every robot's VBIN and the BIN too), or none: no client")
    option(w, "--swarm-map", modes=(SWARM, FAULTS), default=o.DEFAULT_SWARM_MAP, metavar="MAP",
           help=f"map (default {o.DEFAULT_SWARM_MAP})")
    option(w, "--fault-steps", modes=(FAULTS,), type=int, default=o.DEFAULT_FAULT_STEPS, metavar="K",
           help=f"steps of each fault run (default {o.DEFAULT_FAULT_STEPS})")

    e = parser.add_argument_group("every mode")
    e.add_argument("--out", default=o.DEFAULT_OUT, metavar="DIR", help=f"output directory (default {o.DEFAULT_OUT})")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    option(e, "--algorithms", modes=(TABLES, TIMING, SWARM, FAULTS, CHAINS), default=None, metavar="LIST",
           help="comma-separated algorithms (default: all registered for the tables, proposed otherwise and with "
                "--chains local; --faults runs the first; --sight runs binswarm and the oracle, and takes none)")
    add_algorithm_arguments(parser)


def mode_of(args: argparse.Namespace) -> str:
    """The one mode ``args`` ask for; BenchError for two, or for an option of another mode."""
    flags = {TIMING: args.timing, SWARM: args.swarm, FAULTS: args.faults is not None, SIGHT: args.sight is not None}
    chosen = [m for m, on in flags.items() if on]
    if len(chosen) > 1:
        raise BenchError(f"{MODE_NAMES[chosen[0]]} and {MODE_NAMES[chosen[1]]} are two modes: choose one")
    mode = chosen[0] if chosen else (CHAINS if getattr(args, "chains", "single") == "local" else TABLES)
    for opt, modes in getattr(args, GIVEN, {}).items():
        if mode not in modes:
            raise BenchError(f"{opt} is not an option of {MODE_NAMES[mode]} (only of "
                             f"{', '.join(MODE_NAMES[m] for m in modes)})")
    return mode


def run(args: argparse.Namespace) -> int:
    """`swarm bench`: 0; 2 on bad input (one line on stderr); 1 if an algorithm is unavailable."""
    # The modes are imported here, not with the parser: swarm/cli.py builds the parser for every
    # `swarm` command, robot processes included, and the modes pull in numba, zenoh and matplotlib.
    from tools.bench import chains, faults, sight, swarm, tables, timing

    args = _complete(args)
    stopped: tuple[type[BaseException], ...] = (KeyboardInterrupt,)
    try:
        mode = mode_of(args)
        if mode in (SWARM, FAULTS):  # real swarms: SIGTERM, like Ctrl-C, stops their processes first
            from swarm.net.supervisor import Terminated, install_signal_handlers

            install_signal_handlers()
            stopped = (KeyboardInterrupt, Terminated)
        return {TABLES: tables.run, TIMING: timing.run, SWARM: swarm.run, FAULTS: faults.run,
                SIGHT: sight.run, CHAINS: chains.run}[mode](args)
    except stopped as e:
        print(f"swarm bench: stopped ({str(e) or 'SIGINT'}); every process it started has ended", file=sys.stderr)
        return EXIT_STOPPED
    except OptionError as e:
        print(f"swarm bench: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except AlgorithmUnavailable as e:
        print(f"swarm bench: error: {e}", file=sys.stderr)
        return EXIT_FAILURE


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def parser() -> argparse.ArgumentParser:
    """A stand-alone `swarm bench` parser (one-line errors, exit code 2)."""
    p = _Parser(prog="swarm bench", description="The paper's tables and the project's measurements.")
    add_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """`swarm bench` from an argument list (what swarm/cli.py does, without the other commands)."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    return run(args)


def _complete(args: argparse.Namespace) -> argparse.Namespace:
    """Fill options missing from a hand-made Namespace with their defaults."""
    return argparse.Namespace(**{**vars(parser().parse_args([])), **vars(args)})
