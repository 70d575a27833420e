"""The padded grid and the one breadth-first search on it.

A map of H x W cells is padded by a ring of wall cells and flattened row-major (row length
``W + 2``), so the neighbour of flat index ``i`` in heading ``d`` is ``i + moves[d]`` and a cell of
its 3x3 window is ``i + window[k]``, with no bounds checks: the wall ring stops every search at the
border. Robots move between 8-connected cells with corner cutting allowed, so a distance here is
a number of king moves around obstacles.

:func:`wavefront` is the breadth-first search every part of the project uses: layer by layer from
one or more sources, each layer one numpy array, optionally carrying for every reached cell the
bitmask of the first moves that start a shortest path to it. The caller stops it by asking for no
more layers, so a search that finds what it wants nearby touches only the cells near its sources.
:func:`flood` (the cells connected to the sources) and :func:`reachable` (the same on an unpadded
mask) are built on it.

Pure numpy: the world process and every robot process import this module, and only planners that
route with compiled kernels load numba (:mod:`swarm.core.route_kernels`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from swarm.core.geometry import DIRECTIONS, WINDOW

Cell = tuple[int, int]


class PaddedGrid:
    """A map padded by one wall ring and flattened: ``passable`` per flat index (the ring is not),
    neighbour and window offsets, and the conversions between cells and flat indices."""

    def __init__(self, free: np.ndarray) -> None:
        """``free``: (H, W) bool, the cells a search may enter."""
        free = np.asarray(free, bool)
        self.height, self.width = free.shape
        self.stride = self.width + 2
        self.size = (self.height + 2) * self.stride
        self.passable = self.pad(free)
        #: flat offsets of the 8 neighbours, in heading order (see swarm.core.geometry.DIRECTIONS)
        self.moves = DIRECTIONS[:, 0] * self.stride + DIRECTIONS[:, 1]
        #: flat offsets of the 3x3 sensing window, row-major
        self.window = WINDOW[:, 0] * self.stride + WINDOW[:, 1]

    def flat(self, cell: Cell) -> int:
        return (int(cell[0]) + 1) * self.stride + int(cell[1]) + 1

    def cell(self, index: int) -> Cell:
        r, c = divmod(int(index), self.stride)
        return (r - 1, c - 1)

    def cells(self, indices: np.ndarray) -> np.ndarray:
        """(..., 2) map cells of an array of flat indices."""
        r, c = np.divmod(indices, self.stride)
        return np.stack([r - 1, c - 1], axis=-1)

    def pad(self, mask: np.ndarray) -> np.ndarray:
        """An (H, W) array as flat padded values, the ring zero (False)."""
        mask = np.asarray(mask)
        out = np.zeros((self.height + 2, self.stride), mask.dtype)
        out[1:-1, 1:-1] = mask
        return out.ravel()

    def unpad(self, flat: np.ndarray) -> np.ndarray:
        """Flat padded values as the (H, W) map (a copy)."""
        return np.asarray(flat).reshape(self.height + 2, self.stride)[1:-1, 1:-1].copy()


@dataclass
class Search:
    """What :func:`wavefront` fills in: each flat index's distance from the nearest source and,
    if tracked, the set of first moves (a bitmask over headings) that start a shortest path to it."""

    dist: np.ndarray  # int32 per flat index, -1 = not reached
    first: np.ndarray | None  # uint8 per flat index, bit d: heading d starts a shortest path; None: not tracked
    owner: np.ndarray  # int64 scratch per flat index for de-duplicating a layer

    @classmethod
    def empty(cls, size: int, first_moves: bool = True) -> "Search":
        return cls(np.full(size, -1, np.int32), np.zeros(size, np.uint8) if first_moves else None,
                   np.zeros(size, np.int64))

    @property
    def reached(self) -> np.ndarray:
        return self.dist >= 0


def wavefront(grid: PaddedGrid, sources, search: Search) -> Iterator[tuple[int, np.ndarray]]:
    """Breadth-first layers over ``grid.passable`` from ``sources`` (flat indices; a source itself
    need not be passable): yields (distance, the flat indices at that distance), filling ``search``
    as it goes. When a layer is yielded, the distances and first moves of it and of every nearer
    cell are final. Each layer costs numpy work proportional to its size."""
    layer = np.asarray(sources, np.int64).ravel()
    if layer.size > 1:
        layer = np.unique(layer)
    search.dist[layer] = 0
    unseen = grid.passable.copy()  # passable and not reached yet
    unseen[layer] = False
    moves, owner = grid.moves, search.owner
    track = search.first is not None
    bits = (1 << np.arange(len(moves))).astype(np.uint8)
    dist = 0
    while layer.size:
        yield dist, layer
        cand = (layer[:, None] + moves).ravel()
        keep = unseen[cand]
        if track:
            inherit = np.tile(bits, layer.size) if dist == 0 else np.repeat(search.first[layer], len(moves))
            np.bitwise_or.at(search.first, cand[keep], inherit[keep])
        cand = cand[keep]
        unseen[cand] = False
        # de-duplicate without sorting: the last write to a cell's slot names one occurrence
        slot = np.arange(len(cand))
        owner[cand] = slot
        layer = cand[owner[cand] == slot]
        dist += 1
        search.dist[layer] = dist


def flood(grid: PaddedGrid, sources, targets: np.ndarray | None = None) -> np.ndarray:
    """Flat bool: the passable cells 8-connected to any of ``sources`` (the sources included).

    With ``targets`` (flat bool) the search stops as soon as every target cell is reached, and the
    result is the cells reached by then: enough to ask whether the targets are connected."""
    search = Search.empty(grid.size, first_moves=False)
    left = None if targets is None else int(np.count_nonzero(targets))
    for _, layer in wavefront(grid, sources, search):
        if left is not None:
            left -= int(np.count_nonzero(targets[layer]))
            if left <= 0:
                break
    return search.reached


def reachable(free: np.ndarray, seeds: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: the ``free`` cells 8-connected to a ``seeds`` cell ((H, W) bool; seeds that are
    not free reach nothing). ``targets`` ((H, W) bool): stop once all are reached, as :func:`flood`."""
    free = np.asarray(free, bool)
    grid = PaddedGrid(free)
    sources = np.flatnonzero(grid.pad(np.asarray(seeds, bool) & free))
    return grid.unpad(flood(grid, sources, None if targets is None else grid.pad(np.asarray(targets, bool))))
