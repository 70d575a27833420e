"""The bioinspired neural network (BIN): the shunting equation (4) over the grid map.

Each cell is a neuron with activity Q in [-D, B]. External input rho follows eq. (6):
unsearched -> +C, searched free -> 0, searched obstacle -> -C
(docs/conventions.md#grid-and-cell-states).
Excitation spreads through the 8-neighbour lateral weights W_ij = alpha / |e_i - e_j|, so
unsearched regions attract globally while obstacles repel only locally.

The paper gives no integration step, and forward Euler with dt = 1 overshoots (C = 2 against
A = 0.2). So each robot step integrates ``time`` units of BIN time in ``substeps`` sub-steps
with the *exact* solution of eq. (4) while the neighbour input is frozen over the sub-step.
With E = [rho]+ + sum W [Q_j]+ and I = [rho]- frozen, eq. (4) is linear in Q:

    dQ/dt = -(A + E + I) Q + (B E - D I)

whose solution relaxes exponentially towards Q* = (B E - D I) / (A + E + I). Q* is a convex
combination of B, -D and 0, so Q stays in [-D, B] by construction, whatever the step size.

Default: 20 units of BIN time per robot step (4/A) in 4 exact sub-steps of 1/A each. Less time
keeps the activity local, and the global pull of unsearched areas -- the point of the model --
is lost. The choice changes results, so time, sub-steps and scheme are parameters
(docs/conventions.md#the-bin).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Scheme = Literal["exact", "euler"]

#: Lateral neighbour offsets (dr, dc) and their distances, in a fixed order.
NEIGHBOUR_OFFSETS: tuple[tuple[int, int], ...] = (
    (-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1),
)


@dataclass(frozen=True)
class BinParams:
    """Constants of eqs. (4)-(6) (the paper's values) and the integration choice: BIN ``time``
    per robot step, in ``substeps`` sub-steps of ``scheme`` (docs/conventions.md#the-bin)."""

    A: float = 0.2
    B: float = 0.4
    D: float = 0.5
    C: float = 2.0
    alpha: float = 0.1
    time: float = 20.0
    substeps: int = 4
    scheme: Scheme = "exact"

    def __post_init__(self) -> None:
        if self.scheme not in ("exact", "euler"):
            raise ValueError(f"unknown BIN scheme {self.scheme!r}: expected 'exact' or 'euler'")
        if self.substeps < 1 or self.time < 0:
            raise ValueError("BIN time must be >= 0 and substeps >= 1")

    @property
    def weights(self) -> np.ndarray:
        """W_ij for NEIGHBOUR_OFFSETS: alpha for edge neighbours, alpha/sqrt(2) for diagonals."""
        return np.array([self.alpha / np.hypot(dr, dc) for dr, dc in NEIGHBOUR_OFFSETS])


def external_input(searched: np.ndarray, obstacle: np.ndarray, C: float) -> np.ndarray:
    """rho of eq. (6): +C unsearched, 0 searched free, -C searched (known) obstacle."""
    rho = np.where(searched, 0.0, C)
    rho[searched & obstacle] = -C
    return rho


def lateral_input(Q: np.ndarray, params: BinParams) -> np.ndarray:
    """sum_j W_ij [Q_j]+ over the 8 neighbours; cells outside the map contribute nothing."""
    pos = np.maximum(Q, 0.0)
    h, w = Q.shape
    padded = np.zeros((h + 2, w + 2))
    padded[1:-1, 1:-1] = pos
    edge = params.alpha
    diag = params.alpha / np.sqrt(2.0)
    # Sum edge and diagonal neighbours separately: fewer multiplies, and a fixed summation
    # order keeps results bit-identical wherever the same code runs.
    edges = padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
    diags = padded[:-2, :-2] + padded[:-2, 2:] + padded[2:, :-2] + padded[2:, 2:]
    return edge * edges + diag * diags


def integrate(Q: np.ndarray, rho: np.ndarray, params: BinParams) -> np.ndarray:
    """Advance the activity by ``params.time`` of BIN time (one robot step); returns a new array."""
    if params.time == 0:
        return Q.copy()
    h = params.time / params.substeps
    excite_ext = np.maximum(rho, 0.0)
    inhibit = np.maximum(-rho, 0.0)
    A, B, D = params.A, params.B, params.D
    for _ in range(params.substeps):
        excite = excite_ext + lateral_input(Q, params)
        if params.scheme == "exact":
            rate = A + excite + inhibit
            target = (B * excite - D * inhibit) / rate
            Q = target + (Q - target) * np.exp(-rate * h)
        else:
            Q = Q + h * (-A * Q + (B - Q) * excite - (D + Q) * inhibit)
    return Q


def equilibrium(rho: np.ndarray, params: BinParams, tol: float = 1e-12, max_iter: int = 100_000) -> np.ndarray:
    """Fixed point of eq. (4) under constant input, by iterating the exact scheme (for tests/analysis)."""
    Q = np.zeros_like(rho, dtype=float)
    step = BinParams(**{**params.__dict__, "time": 10.0, "substeps": 10, "scheme": "exact"})
    for _ in range(max_iter):
        nxt = integrate(Q, rho, step)
        if np.max(np.abs(nxt - Q)) < tol:
            return nxt
        Q = nxt
    return Q
