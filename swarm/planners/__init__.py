"""The algorithms behind one interface; ``make_planner(name)`` is the only way in.

What each one does and what they share: docs/conventions.md#baselines.
"""

from __future__ import annotations

from importlib import import_module

from swarm.planners.base import Decision, DecisionContext, Planner, check_chains, take_turn
from swarm.planners.config import PlannerConfig

#: name -> "module:Class"; modules import lazily so a broken optional planner cannot break others.
REGISTRY: dict[str, str] = {
    "proposed": "swarm.planners.proposed:ProposedPlanner",
    "bin": "swarm.planners.bin:BinPlanner",
    "dmpc": "swarm.planners.dmpc:DmpcPlanner",
    "arpso": "swarm.planners.arpso:ArpsoPlanner",
    "frontier": "swarm.planners.frontier:FrontierPlanner",
    "random": "swarm.planners.random:RandomPlanner",
    "binswarm": "swarm.planners.binswarm:BinswarmPlanner",
    "oracle": "swarm.planners.oracle:OraclePlanner",
}
ALGORITHMS: tuple[str, ...] = tuple(REGISTRY)
#: those a real swarm runs (``Planner.distributed``), named here so that `swarm launch --help` lists
#: them without importing every planner (a test keeps it in step with the classes)
DISTRIBUTED: tuple[str, ...] = tuple(n for n in ALGORITHMS if n != "oracle")


class UnknownAlgorithm(ValueError):
    pass


def planner_class(name: str) -> type[Planner]:
    if name not in REGISTRY:
        raise UnknownAlgorithm(f"unknown algorithm {name!r}: choose one of {', '.join(ALGORITHMS)}")
    module, cls = REGISTRY[name].split(":")
    return getattr(import_module(module), cls)


def make_planner(name: str, config: PlannerConfig | None = None) -> Planner:
    """The planner ``name`` for ``config``; OptionError when ``config.chains`` is one it lacks."""
    planner = planner_class(name)(config)
    check_chains(planner)
    return planner


__all__ = ["ALGORITHMS", "DISTRIBUTED", "Decision", "DecisionContext", "Planner", "PlannerConfig", "REGISTRY",
           "UnknownAlgorithm", "make_planner", "planner_class", "take_turn"]
