"""Local decision chains: robots that cannot influence each other within a step decide at once.

The paper hands one token down all N robots (Algorithm 4), so a step takes N hops. But a
decision reads and writes the token only near the deciding robot (its :class:`Reach`): the
proposed planner with the local VBIN writes the patch of radius rho = L + 1 + sub-steps around
itself (the swept windows of its L predicted cells, integrated) and reads the patch's frame,
rho + sub-steps (eq. (4) moves a change one cell per frozen-input sub-step); a planner that
only obeys the move rules writes its next cell and reads the cells next to it. Two robots
farther apart (Chebyshev) than one's write radius plus the other's read radius commute: either
order gives both the same input and leaves the same token. So:

1. The order is Algorithm 4's; each robot, in that order, takes the lowest *wave* that no
   earlier robot within the separation holds (greedy colouring). The schedule is the order
   sorted by (wave, place): robots of one wave are pairwise separated.
2. A robot's *parents* are the earlier robots of the schedule within the separation. It waits
   for a :class:`Part` from each (what that decision wrote) and plans on its own BIN with its
   parents' parts applied in schedule order (:func:`token_from_parts`).

Every cell a robot reads was last written, in the single chain run in schedule order, by a
robot within the separation, i.e. by a parent, whose part holds that cell's value then. So
each robot plans on exactly the token the single chain in schedule order hands it, and
`swarm sim` runs that single chain: `launch` == `sim` holds with local chains too. The critical
path, the longest run of parents (:attr:`Schedule.hops`), is the number of waves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.core.belief import Belief
from swarm.core.cooperation import Cell, Token, decision_order, record_decision, start_vbin

CHAIN_MODES = ("single", "local")


@dataclass(frozen=True)
class Reach:
    """How far (Chebyshev cells from the deciding robot) one decision writes and reads the token,
    and whether what it writes includes the VBIN (then its parts carry the VBIN within ``write``)."""

    write: int
    read: int
    vbin: bool = False

    @property
    def patch(self) -> int | None:
        """The radius of the VBIN patch a part carries (None: no VBIN)."""
        return self.write if self.vbin else None

    @property
    def separation(self) -> int:
        """Robots farther apart than this cannot influence each other within a step."""
        return self.write + self.read


class Schedule:
    """One step's decisions: ``order`` (the single chain they are equivalent to), each robot's
    ``parents[r]`` (the earlier robots of ``order`` it waits for, in that order) and
    ``children[r]`` (the later ones that wait for it), and the critical path in :attr:`hops`
    (robots). Built by :func:`schedule`; a robot process asks only about itself, so its parents and
    children are worked out when asked."""

    def __init__(self, order: list[int], ids: list[int] | None = None, near: np.ndarray | None = None,
                 place: np.ndarray | None = None, waves: int | None = None) -> None:
        self.order = order
        # the single chain when ``near`` is None; else near[i, j]: robots ids[i] and ids[j] (Algorithm
        # 4's order) are within reach, and place[i] is where ids[i] stands in ``order``
        self._ids, self._near, self._place = ids or [], near, place
        self._index = {r: i for i, r in enumerate(order if near is None else self._ids)}
        self.parents = _Edges(self, earlier=True)
        self.children = _Edges(self, earlier=False)
        # the critical path: one robot a wave (a robot's wave is the lowest its earlier neighbours
        # leave, so it has a parent in every wave below its own, and none in its own)
        self.hops = len(order) if near is None else (waves or 0)

    def edges(self, robot: int, earlier: bool) -> list[int]:
        i = self._index[robot]
        if self._near is None:
            return self.order[i - 1:i] if earlier else self.order[i + 1:i + 2]
        nb = np.flatnonzero(self._near[i])
        nb = nb[self._place[nb] < self._place[i]] if earlier else nb[self._place[nb] > self._place[i]]
        return [self._ids[j] for j in nb[np.argsort(self._place[nb])].tolist()]


class _Edges:
    """``Schedule.parents`` / ``children``: robot -> list, computed on first use."""

    def __init__(self, schedule: Schedule, earlier: bool) -> None:
        self._schedule, self._earlier, self._cache = schedule, earlier, {}

    def __getitem__(self, robot: int) -> list[int]:
        got = self._cache.get(robot)
        if got is None:
            got = self._cache[robot] = self._schedule.edges(robot, self._earlier)
        return got


def single_chain(order: list[int]) -> Schedule:
    """The paper's chain as a schedule: each robot waits for the one before it."""
    return Schedule(list(order))


def schedule(positions: np.ndarray, seed: int, step: int, alive: np.ndarray | None = None,
             separation: int | None = None) -> Schedule:
    """The step's schedule: Algorithm 4's single chain for ``separation`` None, else waves of
    robots more than ``separation`` apart (module docstring). One O(N^2) vectorised pass for the
    neighbours, then a pass over the pairs within reach."""
    order = decision_order(positions, seed, step, alive)
    if separation is None:
        return single_chain(order)
    pos = np.asarray(positions, np.int64)[order]
    n = len(order)
    near = np.maximum(np.abs(pos[:, None, 0] - pos[None, :, 0]), np.abs(pos[:, None, 1] - pos[None, :, 1])) \
        <= separation
    np.fill_diagonal(near, False)
    later, earlier = np.nonzero(np.tril(near))  # pairs (j, i < j), grouped by j
    bounds = np.searchsorted(later, np.arange(n + 1)).tolist()
    earlier_list = earlier.tolist()
    wave = [0] * n
    for j in range(1, n):
        used = {wave[i] for i in earlier_list[bounds[j]:bounds[j + 1]]}
        w = 0
        while w in used:  # the lowest wave no earlier neighbour holds
            w += 1
        wave[j] = w
    rank = np.lexsort((np.arange(n), np.array(wave)))  # by wave, then by place in Algorithm 4's order
    place = np.empty(n, np.int64)
    place[rank] = np.arange(n)
    return Schedule([order[i] for i in rank.tolist()], order, near, place, max(wave, default=-1) + 1)


@dataclass(frozen=True)
class Part:
    """What one decision wrote into the token, for the robots that wait for it: its next cell and
    planned path and, for a planner with a VBIN, the VBIN patch it integrated (activity and
    swept cells of the window ``rows`` x ``cols``)."""

    robot: int
    cell: Cell
    path: tuple[Cell, ...]
    rows: tuple[int, int] = (0, 0)
    cols: tuple[int, int] = (0, 0)
    q: np.ndarray | None = None
    swept: np.ndarray | None = None


def part_of(token: Token, robot: int, here: Cell, radius: int | None) -> Part:
    """The part ``robot`` (at ``here``) wrote, read from ``token`` right after its turn: its next
    cell, its path (the tail :func:`record_decision` appended last) and, with a VBIN ``radius``,
    the VBIN within that radius of ``here``."""
    cell = token.decided[robot]
    path = tuple(token.planned[len(token.planned) - token.last_path:])
    if radius is None or token.vbin_Q is None or token.vbin_searched is None:
        return Part(robot, cell, path)
    h, w = token.vbin_Q.shape
    rows = (max(here[0] - radius, 0), min(here[0] + radius + 1, h))
    cols = (max(here[1] - radius, 0), min(here[1] + radius + 1, w))
    rs, cs = slice(*rows), slice(*cols)
    return Part(robot, cell, path, rows, cols, token.vbin_Q[rs, cs].copy(), token.vbin_searched[rs, cs].copy())


def token_from_parts(step: int, order: list[int], belief: Belief, parts: list[Part], vbin: bool) -> Token:
    """A robot's input: its own BIN as the VBIN (``vbin``), with its parents' ``parts`` applied in
    the order given (schedule order): their patches written, their decisions recorded."""
    token = Token(step, order)
    if vbin and parts:
        start_vbin(token, belief)
    for part in parts:
        if part.q is not None and token.vbin_Q is not None and token.vbin_searched is not None:
            rs, cs = slice(*part.rows), slice(*part.cols)
            token.vbin_Q[rs, cs] = part.q
            token.vbin_searched[rs, cs] |= part.swept
        record_decision(token, part.robot, part.cell, part.path)
    return token
