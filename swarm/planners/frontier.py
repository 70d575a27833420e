"""Baseline `frontier`: coordinated frontier exploration with utility discounting.

After Burgard, Moors, Stachniss and Schneider, "Coordinated multi-robot exploration", IEEE T-RO
21(3), 2005. Their algorithm, per robot in turn: compute the cost V of reaching every frontier
cell t, pick the t that maximises U_t - beta * V_t, then lower the utility of the cells around
t by P(|t - t'|) (the chance that what the next robot would sense at t' is already sensed by
the one going to t), so the next robot prefers another part of the frontier.

How it is mapped onto this world (the choices the paper leaves open, documented because they
change results):

* **Candidate goals.** A robot senses the 3x3 window of the cell it stands on, so the useful
  places to go are the cells *from which* unsearched cells would be sensed: every reachable cell
  with at least one unsearched cell in its 3x3 window. With the default cost (below) these are
  the searched free cells bordering unsearched ones -- the classic frontier seen from the known
  side, which is where this sensor has to stand.
* **Utility.** Burgard et al. start every frontier cell at U = 1. Here U = (unsearched cells in
  the window) / 9, the expected information gain of standing there, so a goal that would reveal
  a full window beats one that would clip a single cell at the same distance.
* **Cost.** V = breadth-first path length in moves on the 8-connected grid (diagonals and corner
  cutting allowed, as the robots move) from the robot's cell over *searched free* cells, as in
  Burgard et al. (cost over known free space; ``unknown_traversable=False``, the default). The
  goals are then the searched free cells that border unsearched ones, always reachable while
  any such cell is. ``unknown_traversable=True`` plans optimistically through unsearched cells
  too (never unsafe: the next cell is always inside the last sensing window); its shortcuts
  through unknown space often turn out to be walls, so it is not the default.
* **Coordination.** The robots decide one after another in the step's decision order (the
  token passed down the chain, :func:`swarm.core.cooperation.decision_order`). Each one appends its goal
  to ``token.extra["frontier_goals"]`` (a list of ``[row, col]``); every later robot subtracts
  P(d) = max(0, 1 - d / discount_radius) from the utility of each candidate at Euclidean
  distance d from each earlier goal (Burgard's range-based linear discount). Everything it uses
  is in the shared belief, the current positions and the token, so a robot process reproduces
  the in-process choice exactly.
* **Re-planning.** Goals are re-chosen every step (receding horizon) from the current belief,
  so a goal someone else swept on the way is dropped at once; the planner keeps no memory.
* **Ties.** Goals with equal score are split by a seeded draw (``Purpose.FRONTIER``) over
  them in index order.
* **Moving.** The robot takes the first move of a shortest path to its goal. The search from the
  robot carries, for every cell it reaches, the set of first moves that start a shortest path
  to it (a bitmask, OR-ed over all parents), so no second search is needed. Among legal moves
  in the goal's set it prefers the one whose own window would sense more now (free information
  on the way), then a seeded draw (``Purpose.TIE``). If robots earlier in the order block every
  such move, it takes the legal move nearest the goal (Chebyshev). The Decision's path is the
  whole route when the goal is within ``max_path`` moves, else just the next cell (tracing a long
  route back costs a Python loop per cell and nothing downstream needs it).

Search cost: one vectorised breadth-first wavefront over the padded map
(:func:`swarm.core.grid.wavefront`), touching only the cells it reaches, and stopping as soon as
no farther cell can beat the best score found (utility is at most 1, so nothing beyond distance
(1 - best) / beta can win); the worst case is a whole-map search for the last far-away frontier.

The search itself lives in :mod:`swarm.core.frontier_search` (binswarm moves with the same pieces
and falls back to it on large maps); this module is the planner around it.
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
