"""The paper's method: DMPC on the virtual BIN handed down the decision order (Algorithms 3-4).

The first robot of a step starts the VBIN from its own BIN; each robot plans on the VBIN it
receives, avoiding O(R_m), then sweeps its predicted windows in the VBIN and integrates it once
for the next robot (docs/conventions.md#decision-order-and-the-vbin).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.core.bin import BinParams, reach
from swarm.core.chains import Reach
from swarm.core.cooperation import Token, start_vbin, update_vbin
from swarm.core.dmpc import DmpcParams, plan
from swarm.planners.base import Decision, DecisionContext, Planner
from swarm.planners.config import parse_options
from swarm.core.rng import Purpose

VBIN_MODES = ("literal", "local")


@dataclass(frozen=True)
class ProposedParams:
    """Knobs (``--set proposed.KEY=VALUE``).

    ``vbin``: how a robot integrates the VBIN it hands on (Algorithm 3).

    * ``literal`` (the default, the paper's): eq. (4) once over the whole grid after the sweep,
      O(H*W) per decision.
    * ``local``: only the cells within Chebyshev ``radius`` of the deciding robot are
      integrated, each to what the whole-grid integration gives it (to rounding,
      :func:`swarm.core.bin.integrate_patch`); every other cell keeps its value. O(radius^2) per
      decision, whatever the map.

    The radius (``vbin_radius``; 0 derives it as ``L + 1 + substeps``, 8 with the defaults):

    * the sweep changes rho only in the windows of the L predicted cells, which lie at most L
      moves from the robot, so within ``L + 1`` cells of it (the window adds one);
    * during one integration a change of rho or Q travels exactly one cell per frozen-input
      sub-step (:func:`swarm.core.bin.reach`): ``substeps`` cells, whatever the BIN time T and
      the lateral weights W_ij = alpha / |e_i - e_j|, which set how much of it arrives, not how
      far;

    so every cell where this decision's sweep makes the VBIN differ from the VBIN without it
    lies within ``L + 1 + substeps`` of the robot, and is integrated exactly. What ``local``
    drops is the rest of the grid's drift: the literal update also advances every far cell by T
    under an unchanged rho, so the k-th robot of the order plans on a VBIN that has run k*T more
    BIN time everywhere than the robots' own BIN; with ``local`` it has only near the robots
    before it. The DMPC of the next robot reads the (2L+3)^2 patch around itself, so the two
    differ only where that drift changes its choice (README, "Speed", gives the cost in
    coverage).
    """

    vbin: str = "literal"
    vbin_radius: int = 0  # local: the radius of the integrated patch; 0: L + 1 + substeps

    def __post_init__(self) -> None:
        if self.vbin not in VBIN_MODES:
            raise ValueError(f"vbin: expected one of {', '.join(VBIN_MODES)}, got {self.vbin!r}")
        if self.vbin_radius < 0:
            raise ValueError(f"vbin_radius: expected >= 0 (0: derived), got {self.vbin_radius}")

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "ProposedParams":
        return parse_options(cls, "proposed", options)

    def radius(self, dmpc: DmpcParams, bin_params: BinParams, chains: str = "single") -> int | None:
        """The local VBIN's patch radius, or None for the literal whole-grid VBIN. Local chains
        always use the local VBIN: the literal one writes the whole grid, so every decision would
        reach every later robot."""
        if self.vbin == "literal" and chains != "local":
            return None
        return self.vbin_radius or dmpc.horizon + 1 + reach(bin_params)


class ProposedPlanner(Planner):
    name = "proposed"

    def __init__(self, config=None) -> None:
        super().__init__(config)
        self.params = ProposedParams.from_options(self.config.options)
        # every robot's belief integrates with the run's BIN parameters (config.bin)
        self.vbin_radius = self.params.radius(self.config.dmpc, self.config.bin, self.config.chains)

    def token_reach(self) -> Reach | None:
        """With the local VBIN: it writes the integrated patch and the swept windows of its path
        (L + 1 from it, should ``vbin_radius`` be set smaller), and reads the patch's frame,
        :func:`swarm.core.bin.reach` further (its DMPC reads less)."""
        if self.vbin_radius is None:
            return None
        write = max(self.vbin_radius, self.config.dmpc.horizon + 1)
        return Reach(write, write + reach(self.config.bin), vbin=True)

    def begin_step(self, token: Token, ctx: DecisionContext) -> None:
        start_vbin(token, ctx.belief)

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        if token.vbin_Q is None:  # a token that lost its VBIN (e.g. restarted chain): own BIN
            start_vbin(token, ctx.belief)
        belief = ctx.belief
        p = plan(token.vbin_Q, belief.obstacle, token.reserved_mask(belief.shape), ctx.cell,
                 ctx.heading, legal, self.config.dmpc, lambda: ctx.rng(Purpose.TIE))
        if p.heading is not None:
            radius = self.vbin_radius
            update_vbin(token, belief, p.path, None if radius is None else ctx.cell, radius or 0)
        return Decision(p.heading, p.path)
