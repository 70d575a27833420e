"""Run metrics for multi-robot coverage search (paper eqs. (24)-(26)).

Everything here is a pure function of recorded paths, so a run's numbers can be recomputed
from its recording alone (``swarm analyse``) and compared across planners without trusting
the simulator's own bookkeeping.

Conventions:

* grid ``H x W``, cells ``(row, col)``, zero-based;
* a path is an int array ``(K+1, 2)``; ``path[k]`` is the cell after step ``k``
  (``path[0]`` is the start);
* sensing is the 3x3 window centred on the robot, clipped at the border, at step 0 and after
  every step; every cell inside becomes searched, obstacle cells included;
* a robot that died has a shorter path (``died_at + 1`` cells) and senses nothing afterwards,
  so paths of different lengths are accepted everywhere.

Choices the paper leaves open (documented here and in the README):

* **Free coverage** counts searched cells inside the denominator's set only (free cells, and
  reachable ones if a mask is given), so it is bounded by 1 even when robots see free cells
  beyond a wall. With no free cells the curve is 1.0 (nothing left to search).
* **suc** with zero targets is 1.0 (no target was missed).
* **Revisits** count every step of a living robot, stays included, as a "move": a stay lands
  on a cell already visited and is wasted effort just like stepping back. ``count_stays=False``
  drops stays from numerator and denominator.
* **steps_to_95/99/100** in :func:`run_metrics` are read off the *free* coverage curve by
  default: total coverage cannot reach 100 % when obstacle interiors are never in any window,
  so "steps to full coverage" is only meaningful for free cells (``steps_to_curve="total"``
  switches to the paper's S_searched/S_Area curve).
* **steps_to_100_median** in :func:`aggregate` is the median over the runs that reached 100 %,
  like the mean; ``reached_100`` says how many those are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import reachable

__all__ = [
    "Aggregate",
    "RunMetrics",
    "aggregate",
    "coverage_curve",
    "free_coverage_curve",
    "path_distance",
    "path_turns",
    "reachable_from",
    "revisit_rate",
    "run_metrics",
    "searched_after",
    "steps_to",
    "targets_found",
    "team_revisit_rate",
    "turn_angle_total",
]

_EPS = 1e-12
# Offsets of the 3x3 sensing window, as two (9,) arrays for broadcasting.
_DR = np.repeat(np.arange(-1, 2), 3)
_DC = np.tile(np.arange(-1, 2), 3)


# --------------------------------------------------------------------------- helpers


def _as_path(path: ArrayLike) -> NDArray[np.int64]:
    """Coerce one path to an ``(n, 2)`` int64 array; an empty path is allowed (senses nothing)."""
    a = np.asarray(path)
    if a.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"a path must have shape (K+1, 2), got {a.shape}")
    if a.dtype.kind not in "iu" and not np.array_equal(a, np.round(a)):
        raise ValueError("path cells must be integers")
    return a.astype(np.int64, copy=False)


def _check_steps(steps: int) -> int:
    """Reject negative budgets early; a run of 0 steps still has the step-0 sensing."""
    steps = int(steps)
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    return steps


def _check_shape(shape: Sequence[int]) -> tuple[int, int]:
    """Return ``(H, W)`` as ints, rejecting empty grids (coverage would divide by zero)."""
    h, w = (int(shape[0]), int(shape[1]))
    if h <= 0 or w <= 0:
        raise ValueError(f"grid shape must be positive, got {(h, w)}")
    return h, w


# --------------------------------------------------------------------------- coverage


def searched_after(paths: Sequence[ArrayLike], shape: Sequence[int], steps: int) -> NDArray[np.int64]:
    """First step at which each cell entered some robot's 3x3 window, or -1 (never).

    This is the single source of truth for coverage and targets: every other sensing metric
    is a cheap reduction of it. Only ``path[0..steps]`` is used; shorter (dead) paths sense
    until their last cell.

    Vectorised in two passes: ``np.minimum.at`` scatters the earliest step each cell was
    *occupied*, then a 3x3 minimum filter spreads it to the window. A cell X lies in the
    clipped window of a robot at P exactly when X is on the grid and max(|dr|, |dc|) <= 1,
    so filtering over a sentinel-padded grid is exact, border clipping included, and costs
    O(H*W) regardless of how many robots or steps there are.
    """
    h, w = _check_shape(shape)
    steps = _check_steps(steps)
    cells: list[NDArray[np.int64]] = []
    ks: list[NDArray[np.int64]] = []
    for p in paths:
        a = _as_path(p)[: steps + 1]
        if len(a):
            cells.append(a)
            ks.append(np.arange(len(a), dtype=np.int64))
    sentinel = steps + 1
    occupied = np.full((h + 2, w + 2), sentinel, dtype=np.int64)  # one-cell sentinel border
    if cells:
        rc = np.concatenate(cells)
        r, c = rc[:, 0], rc[:, 1]
        if r.min() < 0 or r.max() >= h or c.min() < 0 or c.max() >= w:
            raise ValueError(f"path cell outside the {h}x{w} grid")
        np.minimum.at(occupied.reshape(-1), (r + 1) * (w + 2) + (c + 1), np.concatenate(ks))
    first = occupied[1 : h + 1, 1 : w + 1].copy()
    for dr, dc in zip(_DR.tolist(), _DC.tolist()):
        if dr or dc:
            np.minimum(first, occupied[1 + dr : h + 1 + dr, 1 + dc : w + 1 + dc], out=first)
    first[first == sentinel] = -1
    return first


def _curve_from_first(first: NDArray[np.int64], mask: NDArray[np.bool_] | None, steps: int) -> NDArray[np.float64]:
    """Cumulative fraction of ``mask`` cells searched by each step (1.0 if the mask is empty)."""
    if mask is None:
        vals, total = first.ravel(), first.size
    else:
        vals, total = first[mask], int(mask.sum())
    if total == 0:
        return np.ones(steps + 1, dtype=np.float64)
    counts = np.bincount(vals[vals >= 0], minlength=steps + 1)[: steps + 1]
    return np.cumsum(counts) / float(total)


def coverage_curve(paths: Sequence[ArrayLike], shape: Sequence[int], steps: int) -> NDArray[np.float64]:
    """The paper's coverage S_searched/S_Area after each step k = 0..steps (length steps+1).

    Counts obstacle cells too (they are searched when sensed), exactly as the paper's eq. (24).
    """
    steps = _check_steps(steps)
    return _curve_from_first(searched_after(paths, shape, steps), None, steps)


def free_coverage_curve(
    paths: Sequence[ArrayLike],
    obstacles: ArrayLike,
    steps: int,
    reachable: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Searched free cells / free cells after each step (restricted to ``reachable`` if given).

    Total coverage is capped below 1 by obstacle interiors no window ever reaches; free
    coverage of the reachable area is the fraction a planner can actually drive to 1, so it
    is the fair yardstick across maps with different obstacle density.
    """
    steps = _check_steps(steps)
    obs = np.asarray(obstacles, dtype=bool)
    mask = ~obs
    if reachable is not None:
        reach = np.asarray(reachable, dtype=bool)
        if reach.shape != obs.shape:
            raise ValueError(f"reachable mask shape {reach.shape} != obstacles shape {obs.shape}")
        mask &= reach
    return _curve_from_first(searched_after(paths, obs.shape, steps), mask, steps)


def steps_to(curve: ArrayLike, level: float) -> int | None:
    """First step k with ``curve[k] >= level`` (tolerance 1e-12 for float sums), else None.

    None rather than a sentinel, so an unreached level cannot leak into an average.
    """
    hit = np.flatnonzero(np.asarray(curve, dtype=np.float64) >= level - _EPS)
    return int(hit[0]) if hit.size else None


def found_mask(paths: Sequence[ArrayLike], targets: ArrayLike, shape: Sequence[int], steps: int) -> NDArray[np.bool_]:
    """Per target, whether its cell was inside some window by ``steps`` (O_searched, eq. 26)."""
    t = np.asarray(targets, dtype=np.int64).reshape(-1, 2)
    if len(t) == 0:
        return np.zeros(0, dtype=bool)
    first = searched_after(paths, shape, steps)
    h, w = first.shape
    if t[:, 0].min() < 0 or t[:, 0].max() >= h or t[:, 1].min() < 0 or t[:, 1].max() >= w:
        raise ValueError(f"target cell outside the {h}x{w} grid")
    return first[t[:, 0], t[:, 1]] >= 0


def targets_found(paths: Sequence[ArrayLike], targets: ArrayLike, shape: Sequence[int], steps: int) -> int:
    """Number of targets whose cell was inside some window by ``steps`` (:func:`found_mask`)."""
    return int(np.count_nonzero(found_mask(paths, targets, shape, steps)))


def reachable_from(obstacles: ArrayLike, starts: ArrayLike) -> NDArray[np.bool_]:
    """Free cells 8-connected (corner cutting allowed, as robots move) to any free start cell;
    starts on obstacles or off the map reach nothing.

    The denominator for free coverage: free cells sealed off from every start can never be
    visited, and counting them would penalise planners for the map rather than the plan.
    """
    free = ~np.asarray(obstacles, dtype=bool)
    h, w = free.shape
    seeds = np.zeros((h, w), dtype=bool)
    cells = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < h) & (cells[:, 1] >= 0) & (cells[:, 1] < w)
    seeds[cells[inside, 0], cells[inside, 1]] = True
    return reachable(free, seeds)


# --------------------------------------------------------------------------- path shape


def _moves(path: ArrayLike) -> NDArray[np.int64]:
    """Non-zero displacement vectors of a path (stays dropped: they have no heading)."""
    d = np.diff(_as_path(path), axis=0)
    return d[np.any(d != 0, axis=1)]


def _heading_changes(path: ArrayLike) -> NDArray[np.float64]:
    """Absolute heading change in degrees, wrapped to [0, 180], between consecutive moves."""
    d = _moves(path)
    if len(d) < 2:
        return np.zeros(0, dtype=np.float64)
    ang = np.degrees(np.arctan2(-d[:, 0], d[:, 1]))  # row axis points down; sign is irrelevant
    diff = np.diff(ang)
    return np.abs((diff + 180.0) % 360.0 - 180.0)


def path_distance(path: ArrayLike) -> float:
    """Travelled length: sum of Euclidean step lengths (1 straight, sqrt 2 diagonal, 0 stay)."""
    d = np.diff(_as_path(path), axis=0).astype(np.float64)
    return float(np.hypot(d[:, 0], d[:, 1]).sum()) if len(d) else 0.0


def path_turns(path: ArrayLike) -> int:
    """Number of heading changes between consecutive moves; stays are skipped, not turns.

    A robot that pauses and then continues straight has not turned, so stays are removed
    before comparing headings.
    """
    return int(np.count_nonzero(_heading_changes(path) > 1e-9))


def turn_angle_total(path: ArrayLike) -> float:
    """Total absolute heading change in degrees (each change wrapped to [0, 180]).

    The quantity the DMPC's J2 term (eq. 22) penalises, so smoothness can be compared
    across planners in the same units.
    """
    return float(_heading_changes(path).sum())


# --------------------------------------------------------------------------- revisits


def team_revisit_rate(paths: Sequence[ArrayLike], count_stays: bool = True) -> float:
    """Fraction of robot-moves (steps k >= 1) landing on a cell any robot occupied earlier.

    Visits are ordered by (step, robot id): a cell is "new" for the first robot that lands on
    it, so simultaneous arrivals count as new for the lowest id only. Start cells (step 0)
    count as visited but are not moves. Stays count as revisits unless ``count_stays`` is
    False, in which case they are left out entirely. 0.0 when there are no moves.
    """
    flat_l: list[NDArray[np.int64]] = []
    k_l: list[NDArray[np.int64]] = []
    id_l: list[NDArray[np.int64]] = []
    keep_l: list[NDArray[np.bool_]] = []
    for rid, p in enumerate(paths):
        a = _as_path(p)
        if not len(a):
            continue
        # Any injective cell encoding works here; no grid shape is needed.
        flat_l.append(a[:, 0] * (1 << 32) + a[:, 1])
        k_l.append(np.arange(len(a), dtype=np.int64))
        id_l.append(np.full(len(a), rid, dtype=np.int64))
        keep = np.ones(len(a), dtype=bool)
        if not count_stays and len(a) > 1:
            keep[1:] = np.any(a[1:] != a[:-1], axis=1)
        keep_l.append(keep)
    if not flat_l:
        return 0.0
    flat, k, rid_, keep = (np.concatenate(x) for x in (flat_l, k_l, id_l, keep_l))
    flat, k, rid_ = flat[keep], k[keep], rid_[keep]
    order = np.lexsort((rid_, k))  # by step, then robot id
    flat, k = flat[order], k[order]
    _, first_idx = np.unique(flat, return_index=True)
    is_first = np.zeros(len(flat), dtype=bool)
    is_first[first_idx] = True
    moves = k >= 1
    n_moves = int(np.count_nonzero(moves))
    if n_moves == 0:
        return 0.0
    return float(np.count_nonzero(moves & ~is_first)) / n_moves


def revisit_rate(path: ArrayLike, count_stays: bool = True) -> float:
    """Fraction of one robot's moves landing on a cell it already visited itself.

    The single-robot case of :func:`team_revisit_rate` (same stay convention).
    """
    return team_revisit_rate([path], count_stays=count_stays)


# --------------------------------------------------------------------------- per run / aggregate


@dataclass(frozen=True)
class RunMetrics:
    """Scalar summary of one run; ``cov`` and ``suc`` are eq. (24)/(26)'s cov(i), suc(i)."""

    cov: float
    free_cov: float
    suc: float
    steps_to_95: int | None
    steps_to_99: int | None
    steps_to_100: int | None
    distance: list[float]
    turns: list[int]
    revisit: float


def run_metrics(
    paths: Sequence[ArrayLike],
    obstacles: ArrayLike,
    targets: ArrayLike,
    steps: int,
    reachable: ArrayLike | None = None,
    steps_to_curve: Literal["free", "total"] = "free",
) -> RunMetrics:
    """All per-run numbers from paths alone, within the budget ``steps``.

    ``distance``/``turns`` are per robot (id order) over ``path[0..steps]``; ``revisit`` is the
    team revisit rate. ``steps_to_*`` use the free coverage curve unless
    ``steps_to_curve="total"`` (see the module docstring for why).
    """
    steps = _check_steps(steps)
    obs = np.asarray(obstacles, dtype=bool)
    cut = [_as_path(p)[: steps + 1] for p in paths]
    total = coverage_curve(cut, obs.shape, steps)
    free = free_coverage_curve(cut, obs, steps, reachable)
    t = np.asarray(targets, dtype=np.int64).reshape(-1, 2)
    suc = targets_found(cut, t, obs.shape, steps) / len(t) if len(t) else 1.0
    if steps_to_curve == "free":
        ref = free
    elif steps_to_curve == "total":
        ref = total
    else:
        raise ValueError(f"steps_to_curve must be 'free' or 'total', got {steps_to_curve!r}")
    return RunMetrics(
        cov=float(total[-1]),
        free_cov=float(free[-1]),
        suc=float(suc),
        steps_to_95=steps_to(ref, 0.95),
        steps_to_99=steps_to(ref, 0.99),
        steps_to_100=steps_to(ref, 1.0),
        distance=[path_distance(p) for p in cut],
        turns=[path_turns(p) for p in cut],
        revisit=team_revisit_rate(cut),
    )


@dataclass(frozen=True)
class Aggregate:
    """Summary over N_v runs: eq. (24) Cov_ave, eq. (25) Std, eq. (26) Suc_ave (fractions)."""

    cov_ave: float
    std: float
    suc_ave: float
    n: int
    steps_to_100_median: float | None
    steps_to_100_mean: float | None
    reached_100: int


def aggregate(runs: Sequence[RunMetrics]) -> Aggregate:
    """Combine runs as the paper's tables do.

    Std is the sample standard deviation (divisor N_v - 1, eq. 25), 0.0 for a single run since
    eq. (25) is undefined there. Steps-to-100 statistics are over the runs that reached 100 %
    (None if none did); ``reached_100`` reports how many, so the statistic is never read
    without its sample size.
    """
    if len(runs) == 0:
        raise ValueError("aggregate needs at least one run")
    cov = np.array([r.cov for r in runs], dtype=np.float64)
    suc = np.array([r.suc for r in runs], dtype=np.float64)
    reached = np.array([r.steps_to_100 for r in runs if r.steps_to_100 is not None], dtype=np.float64)
    n = len(runs)
    return Aggregate(
        cov_ave=float(cov.mean()),
        std=float(cov.std(ddof=1)) if n > 1 else 0.0,
        suc_ave=float(suc.mean()),
        n=n,
        steps_to_100_median=float(np.median(reached)) if reached.size else None,
        steps_to_100_mean=float(reached.mean()) if reached.size else None,
        reached_100=int(reached.size),
    )
