"""What one robot knows: which cells are searched, which are known obstacles, and its BIN.

Every robot keeps its own copy; since every robot's copy receives every robot's observations
before the next decision (docs/conventions.md#shared-information), the copies are identical,
which is what lets the distributed swarm reproduce the lockstep simulator exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarm.core.bin import BinParams, external_input, integrate
from swarm.core.geometry import window_slices

#: The 3x3 window's offsets, row-major: a clipped window's cells are these, less the off-map ones.
_WINDOW = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)], np.int64)


@dataclass
class Observation:
    """A robot's 3x3 window at one step: its cell and the obstacle flags of the clipped window."""

    robot: int
    step: int
    cell: tuple[int, int]
    obstacles: np.ndarray  # bool, the clipped window's shape
    targets: tuple[tuple[int, int], ...] = ()


@dataclass
class Belief:
    """One robot's map: searched cells, known obstacles (only searched cells can be known) and
    the BIN activity they drive."""

    searched: np.ndarray  # bool (H, W)
    obstacle: np.ndarray  # bool (H, W): known obstacles
    Q: np.ndarray  # float (H, W): BIN activity
    params: BinParams = field(default_factory=BinParams)

    @classmethod
    def empty(cls, shape: tuple[int, int], params: BinParams | None = None) -> "Belief":
        """Algorithm 1: everything unsearched, Q = 0."""
        return cls(np.zeros(shape, bool), np.zeros(shape, bool), np.zeros(shape, float),
                   params or BinParams())

    @property
    def shape(self) -> tuple[int, int]:
        return self.Q.shape  # type: ignore[return-value]

    def apply(self, obs: Observation) -> None:
        """Mark an observed window searched and record its obstacles (Algorithm 2, lines 1-3)."""
        rs, cs = window_slices(self.shape, obs.cell)
        window = np.asarray(obs.obstacles, bool)
        if window.shape != (rs.stop - rs.start, cs.stop - cs.start):
            raise ValueError(f"observation window {window.shape} does not fit cell {obs.cell}")
        self.searched[rs, cs] = True
        self.obstacle[rs, cs] = window

    def apply_windows(self, cells: np.ndarray, obstacles: np.ndarray) -> None:
        """:meth:`apply` for many observations at once: ``cells`` (N, 2) and their clipped windows'
        obstacle flags one after another, each row-major (as the world sends them). What applying
        them one by one gives (a cell's flag is the same in every window that holds it), in a few
        array operations instead of a few per observation: a robot applies the whole swarm's each step."""
        h, w = self.shape
        rows = (np.asarray(cells, np.int64)[:, 0, None] + _WINDOW[None, :, 0]).ravel()
        cols = (np.asarray(cells, np.int64)[:, 1, None] + _WINDOW[None, :, 1]).ravel()
        on_map = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        rows, cols = rows[on_map], cols[on_map]
        flags = np.asarray(obstacles, bool)
        if flags.shape != rows.shape:
            raise ValueError(f"{flags.size} obstacle flags for {rows.size} window cells")
        self.searched[rows, cols] = True
        self.obstacle[rows, cols] = flags

    def rho(self) -> np.ndarray:
        """The BIN's external input (eq. 6) for this map."""
        return external_input(self.searched, self.obstacle, self.params.C)

    def update_bin(self) -> None:
        """Algorithm 2, lines 4-9: integrate eq. (4) for one robot step."""
        self.Q = integrate(self.Q, self.rho(), self.params)

    def copy(self) -> "Belief":
        return Belief(self.searched.copy(), self.obstacle.copy(), self.Q.copy(), self.params)
