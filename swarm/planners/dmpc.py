"""Baseline `dmpc` [13]: every robot runs the DMPC on its own BIN; no VBIN, no O(R_m).

Robots still respect the move legality of the chain (no collisions, no swaps): that is the
world's rule, not cooperation (docs/conventions.md#baselines).
"""

from __future__ import annotations

import numpy as np

from swarm.core.chains import Reach
from swarm.core.cooperation import Token
from swarm.core.dmpc import plan
from swarm.planners.base import MOVE_RULES_ONLY, Decision, DecisionContext, Planner
from swarm.core.rng import Purpose


class DmpcPlanner(Planner):
    name = "dmpc"

    def token_reach(self) -> Reach:
        return MOVE_RULES_ONLY  # it plans on its own BIN; the token only through the move rules

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        belief = ctx.belief
        p = plan(belief.Q, belief.obstacle, None, ctx.cell, ctx.heading, legal,
                 self.config.dmpc, lambda: ctx.rng(Purpose.TIE))
        return Decision(p.heading, p.path)
