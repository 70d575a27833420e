"""A run's description as flat string metadata: what the world process starts from and what
every recording carries, so `swarm analyse` and `swarm replay --verify` work from the file alone.

One dict, written by :func:`run_metadata` and read back by :func:`scenario_of` and
:func:`config_of`: the supervisor hands it to the world as it is, with no command-line round trip.
"""

from __future__ import annotations

import json
import sys

from swarm import __version__
from swarm.planners.config import PlannerConfig, config_from_dict, config_to_dict
from world.scenario import Scenario, ScenarioError, build_scenario


def run_metadata(run_id: str, scenario: Scenario, algorithm: str, config: PlannerConfig) -> dict[str, str]:
    """The run's id, version, command, scenario (resolved: starts included) and algorithm config."""
    return {"run": run_id, "version": __version__, "command": " ".join(["swarm", *sys.argv[1:]]),
            "seed": str(scenario.seed), "algorithm": algorithm, "map": scenario.grid.source,
            "robots": str(scenario.robots), "steps": str(scenario.steps), "targets": str(len(scenario.targets)),
            "starts": json.dumps(scenario.starts.tolist()), "params": json.dumps(config_to_dict(config))}


def scenario_of(meta: dict[str, str]) -> Scenario:
    """The scenario a metadata dict describes (the same draws of targets: same map and seed)."""
    try:
        return build_scenario(meta["map"], int(meta["robots"]), int(meta["steps"]), int(meta["seed"]),
                              json.loads(meta["starts"]), int(meta["targets"]))
    except (KeyError, ValueError, TypeError) as e:
        raise ScenarioError(f"run metadata: {e}") from None


def config_of(meta: dict[str, str]) -> PlannerConfig:
    """The algorithm configuration a metadata dict carries."""
    return config_from_dict(json.loads(meta.get("params", "{}")))
