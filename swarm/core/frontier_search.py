"""Coordinated frontier search: the goal choice and the move towards it, on a belief.

After Burgard, Moors, Stachniss and Schneider, "Coordinated multi-robot exploration", IEEE T-RO
21(3), 2005: per robot in turn, pick the candidate cell t maximising U_t - beta * V_t (utility
minus path cost), then lower the utility of the cells around t for the robots deciding after it.
The choices this world needs (what a candidate is, the utility, the cost, ties, the move) are
documented with the ``frontier`` planner, which is this search and nothing else; ``binswarm``
moves with the same pieces (its own targets, the same first-move rule) and falls back to
:func:`coordinated_move` on maps too large for routing.

One breadth-first wavefront from the robot (:func:`swarm.core.grid.wavefront`, first moves
tracked) serves both the goal and the move: it stops as soon as no farther cell can beat the best
score found (utility is at most 1, so nothing beyond distance (1 - best) / beta can win), and the
first-move bitmask of the goal gives the shortest-path moves without a second search.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from swarm.core.belief import Belief
from swarm.core.cooperation import Cell, Token
from swarm.core.geometry import DIRECTIONS
from swarm.core.grid import PaddedGrid, Search, wavefront
from swarm.core.rng import Purpose

GOALS_KEY = "frontier_goals"  # token.extra: the goals chosen earlier in this step's order, [row, col] each
TIE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class FrontierParams:
    """The search's knobs; planners read them from ``PlannerConfig(options={"frontier": {...}})``."""

    beta: float = 0.2  # utility (in [0, 1]) given up per move of path cost
    discount_radius: float = 4.0  # P(d) falls linearly from 1 at d = 0 to 0 at this distance
    unknown_traversable: bool = False  # plan paths through unsearched cells too
    max_path: int = 24  # cells of the planned path reported in the Decision


class BeliefGrid(PaddedGrid):
    """A belief as a padded grid: the cells a path may cross, and for every cell the number of
    unsearched cells in its 3x3 window (what standing there would sense)."""

    def __init__(self, searched: np.ndarray, obstacle: np.ndarray, unknown_traversable: bool) -> None:
        """Paths cross known-free cells, and with ``unknown_traversable`` unsearched ones too."""
        super().__init__(~obstacle if unknown_traversable else (searched & ~obstacle))
        h, w = searched.shape
        unsearched = np.zeros((h + 4, w + 4), np.int16)  # two rings, so every 3x3 sum fits
        unsearched[2:-2, 2:-2] = ~searched
        sensed = sum(unsearched[1 + dr:h + 3 + dr, 1 + dc:w + 3 + dc] for dr in (-1, 0, 1) for dc in (-1, 0, 1))
        self.sensed = sensed.ravel()  # per flat index

    def gain(self, indices: np.ndarray) -> np.ndarray:
        """Unsearched cells in each index's 3x3 window."""
        return self.sensed[indices]


def discount(cells: np.ndarray, goals: list[list[int]], radius: float) -> np.ndarray:
    """Burgard's P summed over earlier goals: sum_g max(0, 1 - |cell - g| / radius)."""
    if not goals or radius <= 0:
        return np.zeros(len(cells))
    g = np.asarray(goals, dtype=float).reshape(-1, 2)
    d = np.sqrt(((cells[:, None, :].astype(float) - g[None, :, :]) ** 2).sum(axis=2))
    return np.clip(1.0 - d / radius, 0.0, None).sum(axis=1)


@dataclass(frozen=True)
class Goal:
    """The chosen target: where, how many moves away, and its U - beta * V."""

    index: int  # flat padded index
    distance: int
    score: float


def best_goal(grid: BeliefGrid, start: int, goals: list[list[int]], params: FrontierParams,
              search: Search, rng_factory: Callable[[], np.random.Generator]) -> Goal | None:
    """The candidate (a reachable cell other than ``start`` that would sense something) maximising
    U - beta * V, with U = gain / 9 minus the discount of the earlier ``goals``; searching outwards
    only while a farther cell can still win. Ties: a draw from ``rng_factory()`` over them in index
    order. None when no candidate is reachable."""
    best_score = -np.inf
    tied: list[tuple[int, int]] = []  # (index, distance) of the goals at best_score
    for dist, layer in wavefront(grid, start, search):
        if dist > 0 and params.beta > 0 and 1.0 - params.beta * dist < best_score - TIE_TOLERANCE:
            break
        gain = grid.gain(layer)
        keep = gain > 0
        if dist == 0 or not keep.any():  # its own cell is no goal: it must move anyway
            continue
        idx = layer[keep]
        utility = gain[keep] / 9.0 - discount(grid.cells(idx), goals, params.discount_radius)
        score = utility - params.beta * dist
        top = float(score.max())
        if top > best_score + TIE_TOLERANCE:
            best_score, tied = top, []
        if top >= best_score - TIE_TOLERANCE:
            tied.extend((int(i), dist) for i in idx[score >= best_score - TIE_TOLERANCE])
    if not tied:
        return None
    tied.sort()  # by index: the draw must not depend on the order a layer was built in
    pick = tied[0] if len(tied) == 1 else tied[int(rng_factory().integers(len(tied)))]
    return Goal(pick[0], pick[1], best_score)


def headings_in(mask: int) -> np.ndarray:
    """The headings whose bits are set in a first-move mask."""
    return np.flatnonzero((int(mask) >> np.arange(8)) & 1)


def first_move(grid: BeliefGrid, here: int, goal: Goal, search: Search, legal: np.ndarray,
               rng_factory: Callable[[], np.random.Generator]) -> int:
    """A legal first move of a shortest path to the goal; ties by what it senses, then the rng.

    When robots earlier in the order block every such move, the legal move whose cell is
    fewest open-grid moves (Chebyshev distance) from the goal is taken instead."""
    options = headings_in(search.first[goal.index])
    options = options[legal[options]]
    if len(options) == 0:
        options = np.flatnonzero(legal)
        gr, gc = grid.cell(goal.index)
        hr, hc = grid.cell(here)
        cells = np.array([hr, hc]) + DIRECTIONS[options]
        far = np.abs(cells - np.array([gr, gc])).max(axis=1)  # moves on an open 8-connected grid
        options = options[far == far.min()]
    gain = grid.gain(here + grid.moves[options])
    best = options[gain == gain.max()]
    return int(best[0]) if len(best) == 1 else int(rng_factory().choice(best))


def route(grid: PaddedGrid, goal: Goal, search: Search, heading: int) -> tuple[Cell, ...]:
    """The shortest path to the goal that starts with ``heading``, traced back from the goal
    through cells one move nearer whose first-move set holds that heading (lowest heading order
    on ties). Empty when that heading starts no shortest path."""
    bit = 1 << heading
    if not search.first[goal.index] & bit:
        return ()
    cells = [goal.index]
    here = goal.index
    for d in range(goal.distance - 1, 0, -1):
        nbrs = here - grid.moves
        ok = (search.dist[nbrs] == d) & ((search.first[nbrs] & bit) > 0)
        here = int(nbrs[np.flatnonzero(ok)[0]])
        cells.append(here)
    return tuple(grid.cell(i) for i in reversed(cells))


def coordinated_move(belief: Belief, cell: Cell, token: Token, legal: np.ndarray, params: FrontierParams,
                     rng: Callable[[Purpose], np.random.Generator]) -> tuple[int | None, tuple[Cell, ...]]:
    """One robot's coordinated-frontier decision: (heading, planned path; None and () when nothing
    is legal). It reads the earlier goals from ``token.extra[GOALS_KEY]`` and appends its own.
    With no candidate left it takes any legal move (a ``Purpose.FRONTIER`` draw). The path is the
    whole route when the goal is within ``params.max_path`` moves, else just the next cell."""
    if not legal.any():
        return None, ()
    grid = BeliefGrid(belief.searched, belief.obstacle, params.unknown_traversable)
    here = grid.flat(cell)
    goals: list[list[int]] = token.extra.setdefault(GOALS_KEY, [])
    search = Search.empty(grid.size)
    goal = best_goal(grid, here, goals, params, search, lambda: rng(Purpose.FRONTIER))
    if goal is None:  # nothing left to sense that it can reach: any legal move
        return int(rng(Purpose.FRONTIER).choice(np.flatnonzero(legal))), ()
    heading = first_move(grid, here, goal, search, legal, lambda: rng(Purpose.TIE))
    goals.append(list(grid.cell(goal.index)))
    dr, dc = DIRECTIONS[heading]
    nxt = (cell[0] + int(dr), cell[1] + int(dc))
    path = route(grid, goal, search, heading) if goal.distance <= params.max_path else ()
    return heading, path or (nxt,)
