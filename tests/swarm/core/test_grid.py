"""swarm.core.grid: the padded grid and the one breadth-first search, against plain-Python
breadth-first searches on random masks."""

from __future__ import annotations

from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.geometry import DIRECTIONS, WINDOW
from swarm.core.grid import PaddedGrid, Search, flood, reachable, wavefront


def naive_distances(free: np.ndarray, sources: list[tuple[int, int]]) -> dict[tuple[int, int], int]:
    """King moves from the nearest source over free cells (sources count whatever they are)."""
    h, w = free.shape
    dist = {s: 0 for s in sources}
    queue = deque(sources)
    while queue:
        r, c = queue.popleft()
        for dr, dc in DIRECTIONS.tolist():
            n = (r + dr, c + dc)
            if 0 <= n[0] < h and 0 <= n[1] < w and free[n] and n not in dist:
                dist[n] = dist[(r, c)] + 1
                queue.append(n)
    return dist


@st.composite
def masks(draw, max_side: int = 12):
    """(free mask, a few distinct source cells)."""
    seed = draw(st.integers(0, 10 ** 6))
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    rng = np.random.default_rng(seed)
    free = rng.random((h, w)) >= draw(st.sampled_from([0.0, 0.2, 0.4, 0.6]))
    k = draw(st.integers(1, min(3, h * w)))
    picks = rng.choice(h * w, size=k, replace=False)
    return free, [(int(i // w), int(i % w)) for i in picks]


def full_search(grid: PaddedGrid, sources: list[int], first_moves: bool = True) -> tuple[Search, list]:
    search = Search.empty(grid.size, first_moves)
    layers = [(d, layer.copy()) for d, layer in wavefront(grid, sources, search)]
    return search, layers


@settings(max_examples=150, deadline=None)
@given(masks())
def test_flood_is_a_plain_breadth_first_search(case):
    free, sources = case
    grid = PaddedGrid(free)
    got = grid.unpad(flood(grid, [grid.flat(s) for s in sources]))
    expected = np.zeros_like(free)
    for cell in naive_distances(free, sources):
        expected[cell] = True
    np.testing.assert_array_equal(got, expected)
    # the unpadded form: seeds that are not free reach nothing
    seeds = np.zeros_like(free)
    for s in sources:
        seeds[s] = True
    expected = np.zeros_like(free)
    for cell in naive_distances(free, [s for s in sources if free[s]]):
        expected[cell] = True
    np.testing.assert_array_equal(reachable(free, seeds), expected)


@settings(max_examples=150, deadline=None)
@given(masks())
def test_wavefront_distances_and_layers(case):
    """Every reached cell's distance is the king-move distance around obstacles from the nearest
    source; the layers come in increasing distance, each without repeats and exactly the cells
    at that distance."""
    free, sources = case
    grid = PaddedGrid(free)
    search, layers = full_search(grid, [grid.flat(s) for s in sources])
    ref = naive_distances(free, sources)
    dist = grid.unpad(search.dist)
    for (r, c), d in np.ndenumerate(dist):
        assert d == ref.get((r, c), -1)
    assert [d for d, _ in layers] == list(range(len(layers)))
    for d, layer in layers:
        assert len(set(layer.tolist())) == len(layer)
        assert sorted(grid.cell(i) for i in layer) == sorted(c for c, e in ref.items() if e == d)


@settings(max_examples=100, deadline=None)
@given(masks())
def test_first_move_bits_are_the_moves_that_start_shortest_paths(case):
    free, sources = case
    source = sources[0]
    grid = PaddedGrid(free)
    search, _ = full_search(grid, [grid.flat(source)])
    ref = naive_distances(free, [source])
    after = {}  # distances from the cell each first move leads to
    for h, (dr, dc) in enumerate(DIRECTIONS.tolist()):
        n = (source[0] + dr, source[1] + dc)
        if 0 <= n[0] < free.shape[0] and 0 <= n[1] < free.shape[1] and free[n]:
            after[h] = naive_distances(free, [n])
    for cell, d in ref.items():
        bits = int(search.first[grid.flat(cell)])
        expected = 0 if d == 0 else sum(1 << h for h, far in after.items() if far.get(cell) == d - 1)
        assert bits == expected, (cell, d)


@settings(max_examples=100, deadline=None)
@given(masks(), st.integers(0, 10 ** 6))
def test_flood_stops_once_the_targets_are_in(case, seed):
    free, sources = case
    grid = PaddedGrid(free)
    starts = [grid.flat(s) for s in sources]
    full = flood(grid, starts)
    targets = grid.pad(np.random.default_rng(seed).random(free.shape) < 0.2)
    part = flood(grid, starts, targets)
    assert not (part & ~full).any()  # never beyond the component
    assert (not (targets & ~part).any()) == (not (targets & ~full).any())  # the same answer


def test_untracked_first_moves_and_a_single_source_layer():
    grid = PaddedGrid(np.ones((3, 3), bool))
    search = Search.empty(grid.size, first_moves=False)
    layers = list(wavefront(grid, grid.flat((1, 1)), search))
    assert search.first is None and [d for d, _ in layers] == [0, 1]
    assert sorted(layers[1][1].tolist()) == sorted((grid.flat((1, 1)) + grid.moves).tolist())


@given(st.integers(1, 30), st.integers(1, 30), st.data())
def test_padded_indices_round_trip(h, w, data):
    grid = PaddedGrid(np.ones((h, w), bool))
    r, c = data.draw(st.integers(0, h - 1)), data.draw(st.integers(0, w - 1))
    i = grid.flat((r, c))
    assert grid.cell(i) == (r, c) and grid.passable[i]
    assert grid.cells(np.array([i])).tolist() == [[r, c]]
    for k, (dr, dc) in enumerate(DIRECTIONS.tolist()):
        assert grid.cell(i + grid.moves[k]) == (r + dr, c + dc)
    assert [grid.cell(i + o) for o in grid.window] == [(r + dr, c + dc) for dr, dc in WINDOW.tolist()]
    values = np.arange(h * w).reshape(h, w)
    np.testing.assert_array_equal(grid.unpad(grid.pad(values)), values)
    assert grid.passable.sum() == h * w  # the ring is wall
