"""Baseline `bin` [38]: move to the Moore neighbour with the highest BIN activity (greedy).

It reads the robot's own BIN (no VBIN, no look-ahead); equal activities are split by a seeded
draw (docs/conventions.md#baselines).
"""

from __future__ import annotations

import numpy as np

from swarm.core.chains import Reach
from swarm.core.cooperation import Token
from swarm.core.geometry import DIRECTIONS
from swarm.planners.base import MOVE_RULES_ONLY, Decision, DecisionContext, Planner, choose
from swarm.core.rng import Purpose


class BinPlanner(Planner):
    name = "bin"

    def token_reach(self) -> Reach:
        return MOVE_RULES_ONLY  # it plans on its own BIN; the token only through the move rules

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        Q = ctx.belief.Q
        h, w = Q.shape
        r, c = ctx.cell
        values = np.array([Q[r + dr, c + dc] if 0 <= r + dr < h and 0 <= c + dc < w else -np.inf
                           for dr, dc in DIRECTIONS])
        return Decision(choose(values, legal, lambda: ctx.rng(Purpose.TIE)))
