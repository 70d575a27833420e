"""Ground truth: the map, the targets, what has been searched, and move arbitration.

Pure (no I/O): the lockstep simulator and the world process both drive this same object, so the
authoritative coverage is computed by one piece of code everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.core.belief import Observation
from swarm.core.geometry import window_slices

Cell = tuple[int, int]


@dataclass
class Arbitration:
    """The outcome of one step's moves."""

    positions: np.ndarray  # (N, 2) cells after the step
    refused: list[tuple[int, str]]  # (robot, reason) for every refused move


class World:
    """The true map, the targets and the robots' positions; senses for the robots and
    arbitrates their moves (docs/conventions.md#robots-and-moves, #sensing)."""

    def __init__(self, obstacles: np.ndarray, targets: np.ndarray, starts: np.ndarray) -> None:
        self.obstacles = np.asarray(obstacles, bool)
        self.targets = np.asarray(targets, dtype=np.int64).reshape(-1, 2)
        self.positions = np.asarray(starts, dtype=np.int64).reshape(-1, 2).copy()
        self.searched = np.zeros(self.obstacles.shape, bool)
        self.found = np.zeros(len(self.targets), bool)
        self._target_at = {(int(r), int(c)): i for i, (r, c) in enumerate(self.targets)}
        self.alive = np.ones(len(self.positions), bool)
        problems = self.start_problems(self.positions)
        if problems:
            raise ValueError(problems[0])

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacles.shape  # type: ignore[return-value]

    def start_problems(self, starts: np.ndarray) -> list[str]:
        """Why a set of start cells is unusable (empty when it is fine)."""
        out: list[str] = []
        seen: set[Cell] = set()
        h, w = self.shape
        for i, (r, c) in enumerate(starts):
            cell = (int(r), int(c))
            if not (0 <= cell[0] < h and 0 <= cell[1] < w):
                out.append(f"start of robot {i} {cell} is outside the {w}x{h} map")
            elif self.obstacles[cell]:
                out.append(f"start of robot {i} {cell} is on an obstacle")
            elif cell in seen:
                out.append(f"start of robot {i} {cell} is shared with another robot")
            seen.add(cell)
        return out

    def sense(self, robot: int, step: int) -> Observation:
        """The robot's 3x3 window; marks it searched and the targets in it found."""
        cell = (int(self.positions[robot][0]), int(self.positions[robot][1]))
        rs, cs = window_slices(self.shape, cell)
        self.searched[rs, cs] = True
        found = []
        for r in range(rs.start, rs.stop):
            for c in range(cs.start, cs.stop):
                i = self._target_at.get((r, c))
                if i is not None:
                    self.found[i] = True
                    found.append((r, c))
        return Observation(robot, step, cell, self.obstacles[rs, cs].copy(), tuple(found))

    def sense_all(self, step: int) -> list[Observation]:
        return [self.sense(i, step) for i in range(len(self.positions)) if self.alive[i]]

    def coverage(self) -> float:
        """Searched cells (obstacles included) over all H*W cells: the paper's S_searched/S_Area."""
        return float(self.searched.sum()) / self.searched.size

    def arbitrate(self, proposed: dict[int, Cell]) -> Arbitration:
        """Apply proposed next cells; an illegal move is refused and that robot stays.

        Illegal: not a Moore step, off the map, an obstacle, a cell another robot ends in, or a
        swap. Refusals cascade (a robot that must stay blocks whoever wanted its cell), so the
        loop runs to a fixed point. A robot that is not alive (absent, dead) proposes nothing
        and stays: its body still holds its cell.
        """
        h, w = self.shape
        cur = {i: (int(r), int(c)) for i, (r, c) in enumerate(self.positions)}
        at = {cell: i for i, cell in cur.items()}
        nxt = dict(cur)
        refused: list[tuple[int, str]] = []
        for i, cell in proposed.items():
            if i not in cur or not self.alive[i]:
                continue
            r, c = int(cell[0]), int(cell[1])
            here = cur[i]
            if max(abs(r - here[0]), abs(c - here[1])) > 1:
                refused.append((i, "not a neighbouring cell"))
            elif not (0 <= r < h and 0 <= c < w):
                refused.append((i, "off the map"))
            elif self.obstacles[r, c]:
                refused.append((i, "obstacle"))
            else:
                nxt[i] = (r, c)
        changed = True
        while changed:
            changed = False
            owners: dict[Cell, list[int]] = {}
            for i, cell in nxt.items():
                owners.setdefault(cell, []).append(i)
            for cell, ids in owners.items():
                if len(ids) > 1:
                    movers = [i for i in ids if nxt[i] != cur[i]]
                    for i in movers[1:] if len(movers) == len(ids) else movers:
                        nxt[i] = cur[i]
                        refused.append((i, "occupied"))
                        changed = True
            for i, cell in list(nxt.items()):
                j = at.get(cell)  # the robot standing on the cell i goes to (cells are distinct)
                if j is not None and i < j and nxt[j] == cur[i]:
                    nxt[i], nxt[j] = cur[i], cur[j]
                    refused.extend([(i, "swap"), (j, "swap")])
                    changed = True
        for i, cell in nxt.items():
            self.positions[i] = cell
        return Arbitration(self.positions.copy(), refused)
