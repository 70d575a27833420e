"""The DMPC objective (eqs. 17-23): score every one of the 8^L heading sequences at once.

Because a sequence's predicted cells are fixed offsets from the robot, everything that does not
depend on the map is computed once per (L, beta) and cached: the predicted offsets, which window
cells each predicted step sweeps for the first time, and the turn cost J2. Per decision only a
(2L+3)^2 patch of activity around the robot is gathered, so a decision costs a few small numpy
operations whatever the map size.

Re-sweeping (our reading; docs/conventions.md#dmpc). Eq. (20) read literally rewards the same
rich window again at every predicted step, so a robot would rather hover beside unsearched
cells than sweep them. Here a window cell counts in J1 only at the first predicted step whose
window contains it; a cell swept earlier in the same sequence contributes 0 afterwards, as if
already searched (it is, in the prediction). The normaliser stays eta * Qmax with eta = 9 as in
the paper.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from swarm.core.geometry import DIRECTIONS, N_HEADINGS, WINDOW, turn_steps

TIE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DmpcParams:
    """The DMPC's constants: horizon L, weights of J1 and J2, J1's normaliser eta * q_max and
    J_min, the value of a predicted step on a blocked cell (the paper's values)."""

    horizon: int = 3  # L
    beta1: float = 0.9
    beta2: float = 0.1
    eta: float = 9.0
    j_min: float = -1.0
    q_max: float = 0.4  # Qmax = B of the BIN

    def __post_init__(self) -> None:
        if not 1 <= self.horizon <= 6:
            raise ValueError(f"DMPC horizon must be 1..6, got {self.horizon}")


@dataclass(frozen=True)
class SequenceTable:
    """Map-independent precomputation for one horizon L."""

    horizon: int
    first: np.ndarray  # (S,) first heading of each sequence
    headings: np.ndarray  # (S, L)
    offsets: np.ndarray  # (S, L, 2) predicted cell minus current cell
    pos_index: np.ndarray  # (S, L) flat index of the predicted cell in the patch
    new_cells: np.ndarray  # (S, L, 9) flat patch indices swept first at step l; sentinel = P*P
    turn_cost: np.ndarray  # (N_HEADINGS + 1, S): sum of |turns|/180 over the sequence; row 8 = no previous heading

    @property
    def radius(self) -> int:
        return self.horizon + 1

    @property
    def side(self) -> int:
        return 2 * self.radius + 1


@lru_cache(maxsize=8)
def sequence_table(horizon: int) -> SequenceTable:
    """The 8^L sequences in base-8 order (first heading most significant) and what they sweep."""
    L = horizon
    S = N_HEADINGS**L
    headings = np.array(np.unravel_index(np.arange(S), (N_HEADINGS,) * L)).T.reshape(S, L)
    offsets = np.cumsum(DIRECTIONS[headings], axis=1)
    radius = L + 1
    side = 2 * radius + 1
    sentinel = side * side

    def flat(rc: np.ndarray) -> np.ndarray:
        return (rc[..., 0] + radius) * side + (rc[..., 1] + radius)

    pos_index = flat(offsets)
    windows = flat(offsets[:, :, None, :] + WINDOW[None, None, :, :])  # (S, L, 9)
    new_cells = windows.copy()
    for l in range(1, L):
        earlier = windows[:, :l, :].reshape(S, 1, -1)  # (S, 1, 9l)
        seen = (windows[:, l, :, None] == earlier).any(-1)  # (S, 9)
        new_cells[:, l, :][seen] = sentinel
    turn_cost = np.zeros((N_HEADINGS + 1, S))
    turns = np.array([[turn_steps(a, b) for b in range(N_HEADINGS)] for a in range(N_HEADINGS)]) * 45.0 / 180.0
    inner = turns[headings[:, :-1], headings[:, 1:]].sum(axis=1) if L > 1 else np.zeros(S)
    for prev in range(N_HEADINGS):
        turn_cost[prev] = turns[prev, headings[:, 0]] + inner
    turn_cost[N_HEADINGS] = inner
    return SequenceTable(L, headings[:, 0].copy(), headings, offsets, pos_index, new_cells, turn_cost)


def patch(values: np.ndarray, cell: tuple[int, int], radius: int, fill: float | bool) -> np.ndarray:
    """The (2r+1)^2 square of ``values`` centred on ``cell``; outside the map is ``fill``."""
    h, w = values.shape
    r, c = cell
    side = 2 * radius + 1
    out = np.full((side, side), fill, dtype=values.dtype)
    r0, r1 = max(r - radius, 0), min(r + radius + 1, h)
    c0, c1 = max(c - radius, 0), min(c + radius + 1, w)
    out[r0 - (r - radius):r1 - (r - radius), c0 - (c - radius):c1 - (c - radius)] = values[r0:r1, c0:c1]
    return out


@dataclass(frozen=True)
class Plan:
    heading: int | None  # first heading, None = stay (no legal move)
    path: tuple[tuple[int, int], ...]  # the L predicted cells (empty for a stay)
    value: float


def objective(activity: np.ndarray, obstacle: np.ndarray, reserved: np.ndarray | None,
              cell: tuple[int, int], prev_heading: int | None, params: DmpcParams) -> np.ndarray:
    """J^(L) (eq. 22) for every sequence: beta1 * sum J1 + beta2 * sum J2.

    ``reserved`` marks O(R_m), the cells on paths planned earlier in the decision order (None:
    none). Only the (2L+3)^2 patch around ``cell`` of each grid is read.
    """
    table = sequence_table(params.horizon)
    radius = table.radius
    known = patch(obstacle, cell, radius, True)  # outside the map counts as an obstacle
    gain = np.append(np.where(known, 0.0, patch(activity, cell, radius, 0.0)).ravel(), 0.0)  # + sentinel
    blocked = (known if reserved is None else known | patch(reserved, cell, radius, True)).ravel()
    sums = gain[table.new_cells].sum(axis=2)  # (S, L)
    j1 = np.where(blocked[table.pos_index], params.j_min, sums / (params.eta * params.q_max))
    j2 = -table.turn_cost[N_HEADINGS if prev_heading is None else prev_heading]
    return params.beta1 * j1.sum(axis=1) + params.beta2 * j2


def plan(activity: np.ndarray, obstacle: np.ndarray, reserved: np.ndarray | None, cell: tuple[int, int],
         prev_heading: int | None, legal_first: np.ndarray, params: DmpcParams,
         rng_factory) -> Plan:
    """Eq. (23): the best sequence whose first move is legal; ties drawn with the seeded RNG.

    ``rng_factory`` is called only when there is a tie, so the common case costs no RNG set-up.
    """
    if not legal_first.any():
        return Plan(None, (), float("-inf"))
    table = sequence_table(params.horizon)
    J = objective(activity, obstacle, reserved, cell, prev_heading, params)
    J = np.where(legal_first[table.first], J, -np.inf)
    best = J.max()
    ties = np.flatnonzero(J >= best - TIE_TOLERANCE)
    s = int(ties[0]) if len(ties) == 1 else int(rng_factory().choice(ties))
    r, c = cell
    path = tuple((r + int(dr), c + int(dc)) for dr, dc in table.offsets[s])
    return Plan(int(table.first[s]), path, float(J[s]))
