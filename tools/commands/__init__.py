"""The handlers of the commands that run a scenario or read a recording.

`swarm sim`, `launch`, `replay` and `recover` have a module each here, with a ``run(args)``, so
that a command imports only what it runs. This module turns the scenario and algorithm options
into a Scenario and a PlannerConfig; every problem with them is an OptionError (one line on
stderr, exit code 2) raised before anything runs.
"""

from __future__ import annotations

import argparse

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
