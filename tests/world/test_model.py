import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from world.model import World


def world(n=3):
    obstacles = np.zeros((5, 5), bool)
    obstacles[1, 4] = True
    starts = np.array([[2, 2], [2, 3], [4, 4]])[:n]
    return World(obstacles, np.array([[0, 0]]), starts)


def test_legal_moves_apply():
    w = world()
    arb = w.arbitrate({0: (1, 1), 1: (1, 3), 2: (3, 3)})
    assert arb.positions.tolist() == [[1, 1], [1, 3], [3, 3]] and not arb.refused


def test_illegal_moves_are_refused_and_the_robot_stays():
    w = world()
    arb = w.arbitrate({0: (2, 0), 1: (1, 4), 2: (4, 5)})  # two cells away, obstacle, off the map
    assert arb.positions.tolist() == [[2, 2], [2, 3], [4, 4]]
    assert sorted(r for _, r in arb.refused) == ["not a neighbouring cell", "obstacle", "off the map"]


def test_conflicts_and_swaps_are_refused():
    w = world()
    arb = w.arbitrate({0: (2, 3), 1: (2, 2), 2: (3, 3)})  # 0 and 1 swap
    assert arb.positions.tolist()[:2] == [[2, 2], [2, 3]] and {r for _, r in arb.refused} == {"swap"}
    w = world()
    arb = w.arbitrate({0: (3, 3), 1: (3, 3), 2: (4, 3)})  # 0 and 1 want the same cell
    assert arb.positions.tolist() == [[3, 3], [2, 3], [4, 3]]
    w = world()
    arb = w.arbitrate({0: (2, 3), 2: (3, 3)})  # 0 wants the cell of 1, which stays: cascades
    assert arb.positions.tolist()[0] == [2, 2]


def test_an_absent_robot_keeps_its_cell():
    w = world()
    w.alive[1] = False
    arb = w.arbitrate({0: (2, 3), 1: (1, 3)})
    assert arb.positions.tolist()[:2] == [[2, 2], [2, 3]]


def test_sensing_marks_the_window_and_finds_targets():
    w = world(1)
    w.positions[0] = (1, 1)
    obs = w.sense(0, 0)
    assert obs.targets == ((0, 0),) and w.found.all()
    assert w.searched[:3, :3].all() and w.searched.sum() == 9 and obs.obstacles.shape == (3, 3)


def _naive_arbitration_invariants(before, proposed, after, obstacles):
    """What any arbitration must give: distinct cells, Moore steps onto free cells, no swaps,
    and a robot moves only where it asked to."""
    cells = [tuple(c) for c in after.tolist()]
    assert len(set(cells)) == len(cells)
    for i, (a, b) in enumerate(zip(before.tolist(), after.tolist())):
        if a != b:
            assert tuple(b) == tuple(proposed[i]) and max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1
            assert not obstacles[b[0], b[1]]
    for i in range(len(cells)):
        for j in range(i + 1, len(cells)):
            assert not (cells[i] == tuple(before[j]) and cells[j] == tuple(before[i]) and cells[i] != cells[j])


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 12))
def test_arbitration_keeps_cells_distinct_and_refuses_swaps(seed, n):
    """Crowded random proposals (swaps, shared targets, chains of blocked robots) on a small map."""
    rng = np.random.default_rng(seed)
    obstacles = rng.random((5, 5)) < 0.15
    free = np.argwhere(~obstacles)
    if len(free) < n:
        return
    starts = free[rng.choice(len(free), n, replace=False)]
    w = World(obstacles, np.zeros((0, 2), int), starts)
    proposed = {}
    for i, (r, c) in enumerate(starts.tolist()):
        if rng.random() < 0.3 and n > 1:  # ask for a neighbour's cell: swaps and conflicts
            j = int(rng.integers(n))
            proposed[i] = tuple(starts[j].tolist())
        else:
            proposed[i] = (r + int(rng.integers(-1, 2)), c + int(rng.integers(-1, 2)))
    arb = w.arbitrate(proposed)
    _naive_arbitration_invariants(starts, proposed, arb.positions, obstacles)
