"""Baseline `frontier`: coordinated frontier exploration with utility discounting.

After Burgard, Moors, Stachniss and Schneider, "Coordinated multi-robot exploration", IEEE T-RO
21(3), 2005: each robot in the swarm's order picks the frontier goal maximising utility minus
beta times path cost, then discounts the utility around its goal for the robots after it (the
goals travel in the token). The search is :func:`swarm.core.frontier_search.coordinated_move`;
how the algorithm is mapped onto this world: docs/planners.md#frontier.
"""

from __future__ import annotations

import numpy as np

from swarm.core.cooperation import Token
from swarm.core.frontier_search import GOALS_KEY, FrontierParams, coordinated_move
from swarm.planners.base import Decision, DecisionContext, Planner
from swarm.planners.config import parse_options

__all__ = ["GOALS_KEY", "FrontierParams", "FrontierPlanner"]


class FrontierPlanner(Planner):
    name = "frontier"

    def __init__(self, config=None) -> None:
        super().__init__(config)
        # once: a bad knob fails at construction; override with options={"frontier": {...}}
        self.params = parse_options(FrontierParams, "frontier", self.config.options)

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        heading, path = coordinated_move(ctx.belief, ctx.cell, token, legal, self.params, ctx.rng)
        return Decision(heading, path)
