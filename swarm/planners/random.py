"""Baseline `random`: a uniformly random legal move each step (the floor every method must beat)."""

from __future__ import annotations

import numpy as np

from swarm.core.chains import Reach
from swarm.core.cooperation import Token
from swarm.planners.base import MOVE_RULES_ONLY, Decision, DecisionContext, Planner
from swarm.core.rng import Purpose


class RandomPlanner(Planner):
    name = "random"

    def token_reach(self) -> Reach:
        return MOVE_RULES_ONLY  # it plans on its own BIN; the token only through the move rules

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        options = np.flatnonzero(legal)
        if len(options) == 0:
            return Decision(None)
        return Decision(int(ctx.rng(Purpose.RANDOM_MOVE).choice(options)))
