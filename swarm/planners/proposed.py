"""The paper's method: DMPC on the virtual BIN handed down the decision order (Algorithms 3-4).

The first robot of a step starts the VBIN from its own BIN; each robot plans on the VBIN it
receives, avoiding O(R_m), then sweeps its predicted windows in the VBIN and integrates it once
for the next robot (docs/conventions.md#decision-order-and-the-vbin).
"""

from __future__ import annotations

import numpy as np

from swarm.core.cooperation import Token, start_vbin, update_vbin
from swarm.core.dmpc import plan
from swarm.planners.base import Decision, DecisionContext, Planner
from swarm.core.rng import Purpose


class ProposedPlanner(Planner):
    name = "proposed"

    def begin_step(self, token: Token, ctx: DecisionContext) -> None:
        start_vbin(token, ctx.belief)

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        if token.vbin_Q is None:  # a token that lost its VBIN (e.g. restarted chain): own BIN
            start_vbin(token, ctx.belief)
        belief = ctx.belief
        p = plan(token.vbin_Q, belief.obstacle, token.reserved_mask(belief.shape), ctx.cell,
                 ctx.heading, legal, self.config.dmpc, lambda: ctx.rng(Purpose.TIE))
        if p.heading is not None:
            update_vbin(token, belief, p.path)
        return Decision(p.heading, p.path)
