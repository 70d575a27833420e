"""The handlers of the commands that run a scenario or read a recording.

`swarm sim`, `launch`, `replay` and `recover` have a module each here, with a ``run(args)``, so
that a command imports only what it runs. This module turns the scenario and algorithm options
into a Scenario and a PlannerConfig; every problem with them is an OptionError (one line on
stderr, exit code 2) raised before anything runs.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from swarm.planners import REGISTRY, UnknownAlgorithm, make_planner, planner_class
from swarm.planners.config import OptionError, PlannerConfig, config_from_args
from world.maps import MapError
from world.scenario import Scenario, ScenarioError, build_scenario


def planner_config(args: argparse.Namespace) -> PlannerConfig:
    """The algorithm options as a PlannerConfig, every planner knob checked by building its planner."""
    config = config_from_args(args, tuple(REGISTRY))
    for name in config.options:
        try:
            planner_class(name)(config)  # a bad knob is a one-line error now, not in a robot process
        except (ValueError, TypeError) as e:
            raise OptionError(f"--set: {e}") from None
    algorithm = getattr(args, "algorithm", None)
    if config.chains != "single" and algorithm in REGISTRY:
        make_planner(algorithm, config)  # OptionError when the planner has no local chains
    return config


def scenario_from(args: argparse.Namespace) -> Scenario:
    """The scenario options (and --algorithm) resolved, every input problem an OptionError."""
    try:
        planner_class(args.algorithm)
        return build_scenario(args.map, args.robots, args.steps, args.seed, args.starts, args.targets)
    except (ScenarioError, MapError, UnknownAlgorithm) as e:
        raise OptionError(str(e)) from None


def check_output(path: str | None, what: str, suffixes: tuple[str, ...] = ()) -> None:
    """OptionError, before any work, unless the file ``path`` can be written: not a directory,
    under a directory that exists or can be made and is writable, and with one of ``suffixes``
    when given (a plot's format is its suffix)."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise OptionError(f"{what} {path}: is a directory; give a file name")
    if suffixes and p.suffix.lower() not in suffixes:
        raise OptionError(f"{what} {path}: expected a {' or '.join(suffixes)} file")
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OptionError(f"{what} {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OptionError(f"{what} {path}: cannot write under {parent}")


PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def check_run_outputs(args: argparse.Namespace) -> None:
    """`sim` and `launch`: --json and --plot before the run, not after it."""
    check_output(args.json, "--json")
    check_output(args.plot, "--plot", PLOT_SUFFIXES)


def prepare_planner(algorithm: str) -> None:
    """The planner's one-off work (compiling binswarm's kernels), said on stderr when there is some."""
    import sys

    def write(text: str) -> None:
        sys.stderr.write(text)
        sys.stderr.flush()

    planner_class(algorithm).prepare_telling(write, live=sys.stderr.isatty())
