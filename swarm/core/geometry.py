"""Headings, moves and 3x3 windows on the grid: the motion model of eq. (3) on a Moore lattice.

Heading d in 0..7 means the angle 45*d degrees, counter-clockwise from east, with row 0 at the
top (so "north" is row - 1). The paper's speed adjustment (Remark 1) makes every move take one
step, diagonal or not. Conventions: docs/conventions.md#robots-and-moves and #sensing.
"""

from __future__ import annotations

import numpy as np

#: (drow, dcol) for heading d = 0..7 (0 deg = east, 90 deg = north).
DIRECTIONS: np.ndarray = np.array(
    [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)], dtype=np.int64
)
N_HEADINGS = 8
#: The 3x3 sensing window offsets, row-major.
WINDOW: np.ndarray = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)], dtype=np.int64)


def heading_of(move: tuple[int, int] | np.ndarray) -> int | None:
    """The heading index of a unit move, or None for a stay."""
    dr, dc = int(move[0]), int(move[1])
    if dr == 0 and dc == 0:
        return None
    for d, (r, c) in enumerate(DIRECTIONS):
        if r == dr and c == dc:
            return d
    raise ValueError(f"not a unit move: {(dr, dc)}")


def turn_steps(d1: int, d2: int) -> int:
    """Number of 45-degree increments between two headings (0..4)."""
    diff = abs(d1 - d2) % N_HEADINGS
    return min(diff, N_HEADINGS - diff)


def inside(shape: tuple[int, int], cell: tuple[int, int] | np.ndarray) -> bool:
    """Whether ``cell`` lies on a map of ``shape``."""
    return 0 <= int(cell[0]) < shape[0] and 0 <= int(cell[1]) < shape[1]


def window_slices(shape: tuple[int, int], cell: tuple[int, int] | np.ndarray) -> tuple[slice, slice]:
    """Slices of the 3x3 window centred on ``cell`` clipped at the border (empty if far outside)."""
    r, c = int(cell[0]), int(cell[1])
    return (slice(max(r - 1, 0), max(min(r + 2, shape[0]), 0)),
            slice(max(c - 1, 0), max(min(c + 2, shape[1]), 0)))


def last_heading(path: np.ndarray | list) -> int | None:
    """The heading of the last real move in a path (stays keep the previous heading)."""
    for k in range(len(path) - 1, 0, -1):
        d = heading_of((path[k][0] - path[k - 1][0], path[k][1] - path[k - 1][1]))
        if d is not None:
            return d
    return None


def dilate(mask: np.ndarray) -> np.ndarray:
    """Cells whose 3x3 window (clipped at the border) touches ``mask``: what a robot on any cell of
    ``mask`` senses. Separable and without wrap-around; extra trailing axes are carried along."""
    rows = mask.copy()
    rows[1:] |= mask[:-1]
    rows[:-1] |= mask[1:]
    out = rows.copy()
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out
