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
from swarm.core.bin import external_input, integrate
from swarm.core.geometry import DIRECTIONS, window_slices
from swarm.core.rng import Purpose, rng_for

Cell = tuple[int, int]


def decision_order(positions: np.ndarray, seed: int, step: int, alive: np.ndarray | None = None) -> list[int]:
    """Algorithm 4's order: a seeded random first robot, then repeatedly the nearest unordered one.

    Distances are Euclidean between current cells, ties broken by the lower id. Robots marked
    not alive are left out.
    """
    ids = [i for i in range(len(positions)) if alive is None or alive[i]]
    if not ids:
        return []
    first = ids[first_in_order(seed, step, len(ids))]
    order = [first]
    rest = [i for i in ids if i != first]
    pos = [(int(r), int(c)) for r, c in np.asarray(positions).tolist()]
    while rest:
        r0, c0 = pos[order[-1]]
        nxt = min(rest, key=lambda i: (pos[i][0] - r0) ** 2 + (pos[i][1] - c0) ** 2)  # ties: the lowest id
        order.append(nxt)
        rest.remove(nxt)
    return order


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

    def reserved_mask(self, shape: tuple[int, int]) -> np.ndarray:
        """O(R_m) as a bool grid: the cells of the paths planned so far this step."""
        mask = np.zeros(shape, bool)
        for r, c in self.planned:
            if 0 <= r < shape[0] and 0 <= c < shape[1]:
                mask[r, c] = True
        return mask


def legal_moves(obstacle: np.ndarray, positions: np.ndarray, robot: int, token: Token) -> np.ndarray:
    """Which of the 8 headings are legal first moves for ``robot`` given earlier decisions.

    A robot that has not decided yet -- later in the order, or out of it (absent, dead: its body
    is still there) -- keeps its current cell.
    """
    h, w = obstacle.shape
    here = positions[robot]
    blocked: set[Cell] = set(token.decided.values())
    for other in range(len(positions)):
        if other != robot and other not in token.decided:
            blocked.add((int(positions[other][0]), int(positions[other][1])))
    legal = np.zeros(len(DIRECTIONS), bool)
    for d, (dr, dc) in enumerate(DIRECTIONS):
        r, c = int(here[0] + dr), int(here[1] + dc)
        legal[d] = 0 <= r < h and 0 <= c < w and not obstacle[r, c] and (r, c) not in blocked
    return legal


def start_vbin(token: Token, belief: Belief) -> None:
    """The first robot's VBIN is a copy of its own BIN (Algorithm 4, Step 2)."""
    token.vbin_Q = belief.Q.copy()
    token.vbin_searched = belief.searched.copy()


def update_vbin(token: Token, belief: Belief, path: tuple[Cell, ...]) -> None:
    """Algorithm 3: unsearched cells in the windows of the predicted cells get rho = 0, then one
    BIN update (eq. 4) of the VBIN."""
    assert token.vbin_Q is not None and token.vbin_searched is not None
    swept = token.vbin_searched.copy()
    for cell in path:
        rs, cs = window_slices(swept.shape, cell)
        swept[rs, cs] = True
    rho = external_input(swept, belief.obstacle & belief.searched, belief.params.C)
    token.vbin_Q = integrate(token.vbin_Q, rho, belief.params)
    token.vbin_searched = swept


def record_decision(token: Token, robot: int, next_cell: Cell, path: tuple[Cell, ...]) -> None:
    """Write a robot's next cell and planned path into the token for the robots after it."""
    token.decided[robot] = next_cell
    token.planned.extend(path)


