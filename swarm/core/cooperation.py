"""The collaborative decision mechanism (Algorithms 3-4): the order, the token, the VBIN.

Each step the robots decide one after another. The order starts with a robot drawn from
(seed, step) and continues nearest-neighbour, so every robot derives the same order from the
shared positions without a round of messages. A :class:`Token` travels down the order. It
carries what earlier robots decided: their next cells (so nobody collides or swaps), their
planned paths O(R_m), and -- for the proposed method -- the virtual BIN
(docs/conventions.md#decision-order-and-the-vbin).

Move legality (docs/conventions.md#robots-and-moves): a robot may not enter a known obstacle,
leave the map, take the next cell of a robot earlier in the order, or enter the *current* cell
of a robot later in the order. The last rule is conservative -- a later robot might be boxed in
and have to stay -- and it also makes swaps impossible, so the chain never needs to backtrack.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from swarm.core.belief import Belief
from swarm.core.bin import external_input, integrate, integrate_patch
from swarm.core.geometry import DIRECTIONS, window_slices
from swarm.core.rng import Purpose, rng_for

Cell = tuple[int, int]


def decision_order(positions: np.ndarray, seed: int, step: int, alive: np.ndarray | None = None) -> list[int]:
    """Algorithm 4's order: a seeded random first robot, then repeatedly the nearest unordered one.

    Distances are Euclidean between current cells, ties broken by the lower id. Robots marked
    not alive are left out. The nearest-neighbour chain is O(N^2) by definition. Every robot
    computes it every step, so it is built from one vectorised pass: each robot's ``NEAREST``
    nearest by (squared distance, id), sorted, which the chain walks until it finds an unordered
    one (a robot becomes the chain's end once, so each list is walked once); only a robot whose
    nearest are all ordered needs a pass over the whole row (README, "Speed", times it;
    ``tests/swarm/core/test_cooperation.py`` checks it against the literal definition).
    """
    ids = [i for i in range(len(positions)) if alive is None or alive[i]]
    if not ids:
        return []
    n = len(ids)
    k = first_in_order(seed, step, n)
    pos = np.asarray(positions)[ids].astype(np.int64)
    # (squared distance, id) as one integer: exact, and unique, so every sort is a strict order
    rank = ((pos[:, None, 0] - pos[None, :, 0]) ** 2 + (pos[:, None, 1] - pos[None, :, 1]) ** 2) * n + np.arange(n)
    if n > NEAREST:
        part = np.argpartition(rank, NEAREST - 1, axis=1)[:, :NEAREST]
        near = np.take_along_axis(part, np.argsort(np.take_along_axis(rank, part, 1), axis=1), 1).tolist()
    else:
        near = np.argsort(rank, axis=1).tolist()
    left = np.ones(n, bool)
    left[k] = False
    order = [ids[k]]
    for _ in range(n - 1):
        nxt = next((j for j in near[k] if left[j]), None)
        k = int(np.argmin(np.where(left, rank[k], _FAR))) if nxt is None else nxt
        left[k] = False
        order.append(ids[k])
    return order


NEAREST = 12  # the neighbours per robot the order's chain looks at before a pass over the row
_FAR = np.iinfo(np.int64).max


@lru_cache(maxsize=4096)
def first_in_order(seed: int, step: int, count: int) -> int:
    """Algorithm 4's seeded random first robot: its place among the ``count`` ids to order.
    Cached: every robot of a step and every rehearsal of a plan ask for the same draw, and
    making a generator is not free."""
    return int(rng_for(seed, step, -1, Purpose.ORDER).integers(count))


@dataclass
class Token:
    """What travels down the decision order within one step."""

    step: int
    order: list[int]
    decided: dict[int, Cell] = field(default_factory=dict)  # robot -> its next cell
    planned: list[Cell] = field(default_factory=list)  # O(R_m): cells of earlier planned paths
    vbin_Q: np.ndarray | None = None
    vbin_searched: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # planner-specific (e.g. frontier goals)
    last_path: int = field(default=0, repr=False, compare=False)  # length of the path recorded last
    # Lookups kept in step with ``decided`` and ``planned`` (not sent: a received token rebuilds
    # them once), so a turn costs O(1) in the robots before it, not a pass over all of them.
    _taken: "_Taken | None" = field(default=None, repr=False, compare=False)
    _reserved: "_Reserved | None" = field(default=None, repr=False, compare=False)

    def taken(self) -> dict[Cell, int]:
        """The next cells of the robots that have decided, each with how many claim it."""
        t = self._taken
        if t is None or t.decided is not self.decided or t.count != len(self.decided):
            t = self._taken = _Taken(self.decided)
        return t.cells

    def reserved_mask(self, shape: tuple[int, int]) -> np.ndarray:
        """O(R_m) as a bool grid: the cells of the paths planned so far this step (read-only)."""
        m = self._reserved
        if m is None or m.planned is not self.planned or m.mask.shape != tuple(shape) \
                or m.count > len(self.planned):
            m = self._reserved = _Reserved(self.planned, np.zeros(shape, bool))
        m.catch_up()
        view = m.mask.view()
        view.flags.writeable = False
        return view


class _Taken:
    """``Token.taken``: the next cells in ``decided``, counted; :func:`record_decision` keeps it up."""

    def __init__(self, decided: dict[int, Cell]) -> None:
        self.decided = decided
        self.cells: dict[Cell, int] = {}
        for cell in decided.values():
            self.add(cell)
        self.count = len(decided)

    def add(self, cell: Cell) -> None:
        cell = (int(cell[0]), int(cell[1]))
        self.cells[cell] = self.cells.get(cell, 0) + 1

    def remove(self, cell: Cell) -> None:
        cell = (int(cell[0]), int(cell[1]))
        left = self.cells[cell] - 1
        if left:
            self.cells[cell] = left
        else:
            del self.cells[cell]


class _Reserved:
    """``Token.reserved_mask``: the mask of ``planned``'s first ``count`` cells (``planned`` only
    grows within a step: :func:`record_decision` extends it)."""

    def __init__(self, planned: list[Cell], mask: np.ndarray) -> None:
        self.planned, self.mask, self.count = planned, mask, 0

    def catch_up(self) -> None:
        h, w = self.mask.shape
        for r, c in self.planned[self.count:]:
            if 0 <= r < h and 0 <= c < w:
                self.mask[r, c] = True
        self.count = len(self.planned)


def legal_moves(obstacle: np.ndarray, positions: np.ndarray, robot: int, token: Token) -> np.ndarray:
    """Which of the 8 headings are legal first moves for ``robot`` given earlier decisions.

    A robot that has not decided yet -- later in the order, or out of it (absent, dead: its body
    is still there) -- keeps its current cell. Only the robots next to this one can block it, so
    they are found with one vectorised pass over the positions, and the decided robots' cells
    come from the token's running count (no loop over the robots in Python).
    """
    h, w = obstacle.shape
    pos = np.asarray(positions)
    r0, c0 = int(pos[robot][0]), int(pos[robot][1])
    near = np.flatnonzero((np.abs(pos[:, 0] - r0) <= 1) & (np.abs(pos[:, 1] - c0) <= 1)).tolist()
    waiting = {(int(pos[o][0]), int(pos[o][1])) for o in near if o != robot and o not in token.decided}
    taken = token.taken()
    legal = np.zeros(len(DIRECTIONS), bool)
    for d, (dr, dc) in enumerate(DIRECTIONS):
        r, c = r0 + int(dr), c0 + int(dc)
        legal[d] = 0 <= r < h and 0 <= c < w and not obstacle[r, c] and (r, c) not in taken \
            and (r, c) not in waiting
    return legal


def start_vbin(token: Token, belief: Belief) -> None:
    """The first robot's VBIN is a copy of its own BIN (Algorithm 4, Step 2)."""
    token.vbin_Q = belief.Q.copy()
    token.vbin_searched = belief.searched.copy()


def update_vbin(token: Token, belief: Belief, path: tuple[Cell, ...], around: Cell | None = None,
                radius: int = 0) -> None:
    """Algorithm 3: unsearched cells in the windows of the predicted cells get rho = 0, then one
    BIN update (eq. 4) of the VBIN.

    ``around`` None (the paper's): the whole VBIN is integrated. Otherwise only the cells within
    Chebyshev ``radius`` of ``around`` (the deciding robot's cell) are, to what the whole-grid
    integration would give them (:func:`swarm.core.bin.integrate_patch`); every other cell keeps
    its value (the ``local`` VBIN of ``swarm.planners.proposed.ProposedParams``, which derives
    the radius). The token's VBIN arrays are its own (:func:`start_vbin` copies) and are updated
    in place.
    """
    assert token.vbin_Q is not None and token.vbin_searched is not None
    swept = token.vbin_searched
    for cell in path:
        rs, cs = window_slices(swept.shape, cell)
        swept[rs, cs] = True
    params = belief.params
    if around is None:
        token.vbin_Q = integrate(token.vbin_Q, external_input(swept, belief.obstacle & belief.searched, params.C),
                                 params)
        return
    r, c = around
    integrate_patch(token.vbin_Q,
                    lambda rs, cs: external_input(swept[rs, cs], belief.obstacle[rs, cs] & belief.searched[rs, cs],
                                                  params.C),
                    params, slice(max(r - radius, 0), r + radius + 1), slice(max(c - radius, 0), c + radius + 1))


def record_decision(token: Token, robot: int, next_cell: Cell, path: tuple[Cell, ...]) -> None:
    """Write a robot's next cell and planned path into the token for the robots after it."""
    taken = token._taken
    fresh = taken is not None and taken.decided is token.decided and taken.count == len(token.decided)
    if fresh and robot in token.decided:
        taken.remove(token.decided[robot])
    token.decided[robot] = next_cell
    if fresh:
        taken.add(next_cell)
        taken.count = len(token.decided)
    token.planned.extend(path)
    token.last_path = len(path)
