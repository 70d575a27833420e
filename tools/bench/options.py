"""The bench's options: their defaults and their checks (lists, algorithms, configuration, jobs).

Every mode reads its options through these, so a bad value is one :class:`BenchError` line naming
the option, raised before anything runs. The command written into a report is the one typed
(``sys.argv``). This module stays light (no simulator, no swarm): the parser that every `swarm`
command builds reads its defaults here.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from typing import Sequence

from swarm.planners import ALGORITHMS, PlannerConfig, make_planner, planner_class
from swarm.planners.config import OptionError

DEFAULT_OUT = "out/bench"
DEFAULT_TRIALS = 50
DEFAULT_CHUNK = 10
EXTEND = 3  # runs go on to this many times the paper's step limit, for the steps-to columns
DEFAULT_TIMING_GRIDS = "20x20,40x40,100x100,200x200"
DEFAULT_TIMING_ROBOTS = "2,4,8,16,50,128,256"
DEFAULT_TIMING_STEPS = 30
DEFAULT_SWARM_SIZES = "2,4,8,16,32"
DEFAULT_SWARM_STEPS = 30
DEFAULT_SWARM_MAP = "random:40x40:seed=1"
DEFAULT_FAULT_STEPS = 250


class BenchError(OptionError):
    """Bad bench input: a usage error, one line (`swarm bench` prints it and exits with code 2)."""


class AlgorithmUnavailable(RuntimeError):
    """A registered algorithm whose module cannot be imported (exit code 1)."""


def int_list(text: str, option: str) -> list[int]:
    """``2,4,8`` -> [2, 4, 8]."""
    try:
        out = [int(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise BenchError(f"{option}: expected comma-separated whole numbers, got {text!r}") from None
    if not out:
        raise BenchError(f"{option}: empty list")
    return out


def grid_list(text: str, option: str) -> list[tuple[int, int]]:
    """``20x20,40x30`` -> [(20, 20), (40, 30)] (W, H)."""
    out = []
    for part in text.replace(" ", "").split(","):
        if not part:
            continue
        bits = part.lower().split("x")
        try:
            w, h = int(bits[0]), int(bits[1])
            if len(bits) != 2 or w <= 0 or h <= 0:
                raise ValueError
        except (ValueError, IndexError):
            raise BenchError(f"{option}: {part!r} is not WxH with positive sizes") from None
        out.append((w, h))
    if not out:
        raise BenchError(f"{option}: empty list")
    return out


def resolve_algorithms(text: str | None, default: Sequence[str]) -> list[str]:
    """``--algorithms`` (None: ``default``), each a registered name, in order, once."""
    if text is None:
        return list(default)
    names = [x for x in text.replace(" ", "").split(",") if x]
    if not names:
        raise BenchError("--algorithms: empty list")
    for n in names:
        if n not in ALGORITHMS:
            raise BenchError(f"--algorithms: unknown algorithm {n!r}: choose from {', '.join(ALGORITHMS)}")
    return list(dict.fromkeys(names))


def require_distributed(algorithms: Sequence[str], mode: str) -> None:
    """The real-swarm modes cannot run planners that read the ground truth (the oracle)."""
    for name in algorithms:
        if not planner_class(name).distributed:
            raise BenchError(f"{mode}: algorithm {name!r} reads the ground truth: it runs in `swarm sim` and the "
                             "tables only")


def require_local_chains(algorithms: Sequence[str], config: PlannerConfig) -> None:
    """Under ``--chains local`` every algorithm must have local chains (swarm.core.chains): else
    one BenchError line naming it, before anything runs."""
    if config.chains != "local":
        return
    for name in algorithms:
        make_planner(name, config)  # OptionError (one line, exit 2) when it has no local chains


def check_loadable(algorithms: Sequence[str]) -> None:
    """Every algorithm's module imports, or AlgorithmUnavailable naming it."""
    for name in algorithms:
        try:
            planner_class(name)
        except ImportError as e:
            raise AlgorithmUnavailable(f"algorithm {name!r} cannot be imported ({type(e).__name__}: {e}); "
                                       "choose others with --algorithms") from None


def resolve_jobs(args: argparse.Namespace) -> int:
    """``--jobs``, default: every CPU."""
    jobs = (os.cpu_count() or 1) if args.jobs is None else args.jobs
    if jobs <= 0:
        raise BenchError(f"--jobs must be >= 1, got {jobs}")
    return jobs


def check_trials(args: argparse.Namespace) -> None:
    """``--trials`` and ``--extend`` (the tables and ``--sight``)."""
    if args.trials <= 0:
        raise BenchError(f"--trials must be >= 1, got {args.trials}")
    if args.extend < 1:
        raise BenchError(f"--extend must be >= 1, got {args.extend}")


def typed_command() -> str:
    """The command as typed, for the reports (``swarm`` and the arguments, quoted for a shell)."""
    return shlex.join(["swarm", *sys.argv[1:]])


def jsonable_args(args: argparse.Namespace) -> dict:
    """The options JSON can write, for the reports."""
    return {k: v for k, v in vars(args).items() if isinstance(v, (str, int, float, bool, type(None), list))}
