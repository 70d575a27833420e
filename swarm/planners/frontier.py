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
  too (never unsafe: the next cell is always inside the last sensing window); on generated
  20x20 maps it covered about 0.5-1 % less, its shortcuts through unknown space often being walls.
* **Coordination.** The robots decide in the swarm's order (SPEC §4). Each one appends its goal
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

Search cost: one vectorised breadth-first wavefront over a padded flat index, touching only the
cells it reaches, and stopping as soon as no farther cell can beat the best score found (utility
is at most 1, so nothing beyond distance (1 - best) / beta can win). Typical decisions take
0.2-0.5 ms on 20x20 to 200x200 maps; the worst case, a whole-map search for the last far-away
frontier of a 200x200 map, about 7 ms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.core.cooperation import Cell, Token
from swarm.core.geometry import DIRECTIONS
from swarm.planners.base import Decision, DecisionContext, Planner, parse_options
from swarm.core.rng import Purpose

GOALS_KEY = "frontier_goals"
TIE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class FrontierParams:
    """The variant's knobs; override any with ``PlannerConfig(options={"frontier": {...}})``."""

    beta: float = 0.2  # utility (in [0, 1]) given up per move of path cost
    discount_radius: float = 4.0  # P(d) falls linearly from 1 at d = 0 to 0 at this distance
    unknown_traversable: bool = False  # plan paths through unsearched cells too
    max_path: int = 24  # cells of the planned path reported in the Decision

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "FrontierParams":
        return parse_options(cls, "frontier", options)


@dataclass(frozen=True)
class PaddedGrid:
    """The map padded by one wall cell all round and flattened, so a neighbour is ``i + offset``
    with no bounds checks (the wall ring stops every search at the border)."""

    height: int
    width: int
    passable: np.ndarray  # (H+2)*(W+2) bool
    sensed: np.ndarray  # (H+2)*(W+2) int: unsearched cells in each cell's 3x3 window
    moves: np.ndarray  # (8,) flat offsets, in heading order

    @property
    def stride(self) -> int:
        return self.width + 2

    def flat(self, cell: Cell) -> int:
        return (cell[0] + 1) * self.stride + cell[1] + 1

    def cell(self, index: int) -> Cell:
        r, c = divmod(int(index), self.stride)
        return (r - 1, c - 1)

    def cells(self, indices: np.ndarray) -> np.ndarray:
        r, c = np.divmod(indices, self.stride)
        return np.stack([r - 1, c - 1], axis=-1)

    def gain(self, indices: np.ndarray) -> np.ndarray:
        """Unsearched cells in each index's 3x3 window: what standing there would sense."""
        return self.sensed[indices]


def padded_grid(searched: np.ndarray, obstacle: np.ndarray, unknown_traversable: bool) -> PaddedGrid:
    """Build the flat padded view of a belief (one pass over the map per decision)."""
    h, w = searched.shape
    free = ~obstacle if unknown_traversable else (searched & ~obstacle)
    passable = np.zeros((h + 2, w + 2), bool)
    passable[1:-1, 1:-1] = free
    unsearched = np.zeros((h + 4, w + 4), np.int16)  # two rings, so every 3x3 sum fits
    unsearched[2:-2, 2:-2] = ~searched
    sensed = sum(unsearched[1 + dr:h + 3 + dr, 1 + dc:w + 3 + dc] for dr in (-1, 0, 1) for dc in (-1, 0, 1))
    stride = w + 2
    moves = np.array([dr * stride + dc for dr, dc in DIRECTIONS], dtype=np.int64)
    return PaddedGrid(h, w, passable.ravel(), sensed.ravel(), moves)


@dataclass
class Search:
    """A breadth-first search from the robot: distances, and for every reached cell the set of
    first moves (a bitmask over headings) that start a shortest path to it."""

    dist: np.ndarray  # int32 per flat index, -1 = not reached
    first: np.ndarray  # uint8 per flat index: bit d set if heading d starts a shortest path
    owner: np.ndarray  # int64 scratch per flat index for de-duplicating a layer

    @classmethod
    def empty(cls, size: int) -> "Search":
        return cls(np.full(size, -1, np.int32), np.zeros(size, np.uint8), np.zeros(size, np.int64))


def wavefront(grid: PaddedGrid, source: int, search: Search):
    """Breadth-first layers from ``source`` over passable cells: yields (distance, indices).

    Filling ``search`` as it goes; each layer costs numpy work proportional to its size, so a
    search that stops early touches only the cells near the robot.
    """
    search.dist[source] = 0
    layer = np.array([source], dtype=np.int64)
    bits = (1 << np.arange(len(grid.moves))).astype(np.uint8)
    dist = 0
    while layer.size:
        yield dist, layer
        cand = (layer[:, None] + grid.moves[None, :]).ravel()
        inherit = bits if dist == 0 else np.repeat(search.first[layer], len(grid.moves))
        keep = grid.passable[cand] & (search.dist[cand] < 0)
        cand, inherit = cand[keep], inherit[keep]
        np.bitwise_or.at(search.first, cand, inherit)
        # de-duplicate without sorting: the last write to a cell's slot names one occurrence
        slot = np.arange(len(cand))
        search.owner[cand] = slot
        layer = cand[search.owner[cand] == slot]
        dist += 1
        search.dist[layer] = dist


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


def best_goal(grid: PaddedGrid, start: int, goals: list[list[int]], params: FrontierParams,
              search: Search, rng_factory) -> Goal | None:
    """The candidate maximising U - beta * V, searching outwards only while it can still win."""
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


def first_move(grid: PaddedGrid, here: int, goal: Goal, search: Search, legal: np.ndarray,
               rng_factory) -> int:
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


class FrontierPlanner(Planner):
    name = "frontier"

    def __init__(self, config=None) -> None:
        super().__init__(config)
        self.params = FrontierParams.from_options(self.config.options)  # once: a bad knob fails at construction

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        if not legal.any():
            return Decision(None)
        params = self.params
        belief = ctx.belief
        grid = padded_grid(belief.searched, belief.obstacle, params.unknown_traversable)
        here = grid.flat(ctx.cell)
        goals: list[list[int]] = token.extra.setdefault(GOALS_KEY, [])
        search = Search.empty(grid.passable.size)
        goal = best_goal(grid, here, goals, params, search, lambda: ctx.rng(Purpose.FRONTIER))
        if goal is None:  # nothing left to sense that it can reach: any legal move
            options = np.flatnonzero(legal)
            return Decision(int(ctx.rng(Purpose.FRONTIER).choice(options)))
        heading = first_move(grid, here, goal, search, legal, lambda: ctx.rng(Purpose.TIE))
        goals.append(list(grid.cell(goal.index)))
        dr, dc = DIRECTIONS[heading]
        nxt = (ctx.cell[0] + int(dr), ctx.cell[1] + int(dc))
        path = route(grid, goal, search, heading) if goal.distance <= params.max_path else ()
        return Decision(heading, path or (nxt,))
