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

Because the neighbour input is frozen within a sub-step, a change travels exactly one cell per
sub-step (:func:`reach`), so a patch of the grid can be integrated on its own, with a halo of
``substeps`` cells, to the values the whole grid's integration gives it
(:func:`integrate_patch`, the ``local`` VBIN of the proposed planner).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

Scheme = Literal["exact", "euler"]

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


def external_input(searched: np.ndarray, obstacle: np.ndarray, C: float) -> np.ndarray:
    """rho of eq. (6): +C unsearched, 0 searched free, -C searched (known) obstacle."""
    rho = np.where(searched, 0.0, C)
    rho[searched & obstacle] = -C
    return rho


def lateral_input(Q: np.ndarray, params: BinParams) -> np.ndarray:
    """sum_j W_ij [Q_j]+ over the 8 neighbours; cells outside the map contribute nothing."""
    h, w = Q.shape
    padded = np.zeros((h + 2, w + 2))
    np.maximum(Q, 0.0, out=padded[1:-1, 1:-1])
    edge = params.alpha
    diag = params.alpha / np.sqrt(2.0)
    # Sum edge and diagonal neighbours separately: fewer multiplies, and a fixed summation
    # order keeps results bit-identical wherever the same code runs. In place: the same
    # operations in the same order as ((a + b) + c) + d, without the temporaries.
    edges = padded[:-2, 1:-1] + padded[2:, 1:-1]
    edges += padded[1:-1, :-2]
    edges += padded[1:-1, 2:]
    diags = padded[:-2, :-2] + padded[:-2, 2:]
    diags += padded[2:, :-2]
    diags += padded[2:, 2:]
    edges *= edge
    diags *= diag
    edges += diags
    return edges


def integrate(Q: np.ndarray, rho: np.ndarray, params: BinParams) -> np.ndarray:
    """Advance the activity by ``params.time`` of BIN time (one robot step); returns a new array."""
    if params.time == 0:
        return Q.copy()
    h = params.time / params.substeps
    excite_ext = np.maximum(rho, 0.0)
    inhibit = np.maximum(-rho, 0.0)
    A, B, D = params.A, params.B, params.D
    if params.scheme != "exact":
        for _ in range(params.substeps):
            excite = excite_ext + lateral_input(Q, params)
            Q = Q + h * (-A * Q + (B - Q) * excite - (D + Q) * inhibit)
        return Q
    d_inhibit = D * inhibit
    for _ in range(params.substeps):
        # target = (B E - D I) / (A + E + I); Q <- target + (Q - target) exp(-(A + E + I) h),
        # in place, each operation as written (IEEE + and * commute, so the bits are the same)
        excite = lateral_input(Q, params)
        excite += excite_ext
        rate = excite + A
        rate += inhibit
        target = excite
        target *= B
        target -= d_inhibit
        target /= rate
        rate *= -h
        np.exp(rate, out=rate)
        Q = Q - target
        Q *= rate
        Q += target
    return Q


def reach(params: BinParams) -> int:
    """How far (Chebyshev cells) a change of Q or rho travels during one :func:`integrate`.

    Within a sub-step the neighbour input is frozen, so a cell's new value depends only on its
    own and its 8 neighbours' values at the start of the sub-step: a change moves exactly one
    cell per sub-step, ``substeps`` cells per robot step, whatever ``time``, ``alpha`` (W_ij
    scales how much of it arrives, not how far) and the scheme. No time integrated: no reach.
    """
    return params.substeps if params.time > 0 else 0


def integrate_patch(Q: np.ndarray, rho: Callable[[slice, slice], np.ndarray], params: BinParams,
                    rows: slice, cols: slice) -> None:
    """In place: ``Q[rows, cols]`` advanced as :func:`integrate` of the whole grid would advance it;
    every other cell keeps its value. ``rho(rs, cs)`` gives the external input on ``[rs, cs]``.

    Only the patch grown by :func:`reach` cells on each side (clipped to the map) is integrated:
    the frame's outer ring sees zeros beyond it instead of its real neighbours, but that error
    travels one cell per sub-step and so stops ``reach`` cells inside, short of the patch. Inside
    the patch the result equals the full integration up to floating-point rounding (the same
    operations on the same numbers; tests/swarm/core/test_bin.py checks it to 1e-12 on random
    grids). The cost is the frame's cells, not the map's.
    """
    h, w = Q.shape
    rows, cols = slice(*rows.indices(h)[:2]), slice(*cols.indices(w)[:2])
    if rows.stop <= rows.start or cols.stop <= cols.start:
        return
    m = reach(params)
    fr = slice(max(rows.start - m, 0), min(rows.stop + m, h))
    fc = slice(max(cols.start - m, 0), min(cols.stop + m, w))
    out = integrate(Q[fr, fc], rho(fr, fc), params)
    Q[rows, cols] = out[rows.start - fr.start:rows.stop - fr.start, cols.start - fc.start:cols.stop - fc.start]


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
