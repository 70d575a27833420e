"""Tests for swarm.core.metrics: hand-computed cases, border/dead-robot edge cases, properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.metrics import (
    Aggregate,
    RunMetrics,
    aggregate,
    coverage_curve,
    free_coverage_curve,
    path_distance,
    path_turns,
    reachable_from,
    revisit_rate,
    run_metrics,
    searched_after,
    steps_to,
    targets_found,
    team_revisit_rate,
    turn_angle_total,
)

# One robot on a 5x5 grid: E, SE, S.
HAND = np.array([[0, 0], [0, 1], [1, 2], [2, 2]])
HAND_FIRST = np.array(
    [
        [0, 0, 1, 2, -1],
        [0, 0, 1, 2, -1],
        [-1, 2, 2, 2, -1],
        [-1, 3, 3, 3, -1],
        [-1, -1, -1, -1, -1],
    ]
)


def brute_searched_after(paths, shape, steps):
    """Reference: loop over every (robot, step, window cell)."""
    h, w = shape
    out = np.full((h, w), -1, dtype=np.int64)
    for p in paths:
        for k, (r, c) in enumerate(np.asarray(p).reshape(-1, 2)[: steps + 1]):
            for rr in range(max(0, r - 1), min(h, r + 2)):
                for cc in range(max(0, c - 1), min(w, c + 2)):
                    if out[rr, cc] == -1 or k < out[rr, cc]:
                        out[rr, cc] = k
    return out


# --------------------------------------------------------------------------- coverage by hand


def test_searched_after_hand_5x5():
    np.testing.assert_array_equal(searched_after([HAND], (5, 5), 3), HAND_FIRST)


def test_coverage_curve_hand_5x5():
    # 4 cells at the corner, +2 along the top edge, +5 at (1,2), +3 at (2,2).
    np.testing.assert_allclose(coverage_curve([HAND], (5, 5), 3), np.array([4, 6, 11, 14]) / 25)


def test_budget_truncates_and_short_path_stops_sensing():
    np.testing.assert_allclose(coverage_curve([HAND], (5, 5), 1), np.array([4, 6]) / 25)
    # A path shorter than the budget is a dead robot: coverage stays flat after its end.
    np.testing.assert_allclose(coverage_curve([HAND], (5, 5), 5), np.array([4, 6, 11, 14, 14, 14]) / 25)
    first = searched_after([HAND], (5, 5), 1)
    assert first.max() == 1 and first[0, 3] == -1


@pytest.mark.parametrize(
    ("cell", "n"),
    [((0, 0), 4), ((4, 4), 4), ((0, 4), 4), ((4, 0), 4), ((0, 2), 6), ((2, 0), 6), ((2, 2), 9)],
)
def test_border_clipping(cell, n):
    first = searched_after([np.array([cell])], (5, 5), 0)
    assert int((first == 0).sum()) == n
    assert coverage_curve([np.array([cell])], (5, 5), 0)[0] == pytest.approx(n / 25)


def test_tiny_grids():
    assert coverage_curve([np.array([[0, 0]])], (1, 1), 0).tolist() == [1.0]
    np.testing.assert_array_equal(searched_after([np.array([[0, 1], [0, 2]])], (1, 4), 1), [[0, 0, 0, 1]])


def test_dead_robot():
    alive = HAND
    dead = np.array([[4, 4], [4, 3]])  # died at step 1
    first = searched_after([alive, dead], (5, 5), 3)
    assert first[4, 4] == 0 and first[3, 4] == 0
    assert first[4, 2] == 1  # seen from (4, 3) at step 1
    assert first[4, 1] == -1  # would be seen only had it kept going
    assert first[3, 2] == 1  # seen from (4, 3) before the live robot gets there
    assert first[3, 1] == 3  # seen by the live robot at step 3
    np.testing.assert_array_equal(first, brute_searched_after([alive, dead], (5, 5), 3))
    # Dead at start (one cell) and empty paths are accepted.
    first = searched_after([np.array([[2, 2]]), np.zeros((0, 2), dtype=int)], (5, 5), 4)
    assert (first == 0).sum() == 9 and (first == -1).sum() == 16


def test_no_robots():
    assert coverage_curve([], (3, 3), 2).tolist() == [0.0, 0.0, 0.0]
    assert (searched_after([], (3, 3), 2) == -1).all()


def test_invalid_inputs():
    with pytest.raises(ValueError):
        searched_after([np.array([[5, 0]])], (5, 5), 0)
    with pytest.raises(ValueError):
        searched_after([np.array([[0, -1]])], (5, 5), 0)
    with pytest.raises(ValueError):
        searched_after([np.array([0, 1, 2])], (5, 5), 0)
    with pytest.raises(ValueError):
        searched_after([HAND], (5, 5), -1)
    with pytest.raises(ValueError):
        searched_after([np.array([[0.5, 1.0]])], (5, 5), 0)


def test_accepts_lists_and_float_integers():
    np.testing.assert_array_equal(searched_after([HAND.tolist()], (5, 5), 3), HAND_FIRST)
    np.testing.assert_array_equal(searched_after([HAND.astype(float)], (5, 5), 3), HAND_FIRST)


# --------------------------------------------------------------------------- free coverage


def wall_map():
    obs = np.zeros((5, 5), dtype=bool)
    obs[:, 2] = True  # full wall: columns 0-1 and 3-4 are separate regions
    return obs


def test_free_coverage_hand():
    obs = wall_map()
    path = np.array([[0, 0], [1, 1], [2, 1]])
    # step 0: (0,0),(0,1),(1,0),(1,1); step 1 adds (2,0),(2,1); step 2 adds (3,0),(3,1).
    # The wall cells seen are searched but not free.
    np.testing.assert_allclose(free_coverage_curve([path], obs, 2), np.array([4, 6, 8]) / 20)
    reach = reachable_from(obs, [(0, 0)])
    np.testing.assert_allclose(free_coverage_curve([path], obs, 2, reach), np.array([4, 6, 8]) / 10)
    # Total coverage counts the wall cells it saw: step 1 sees (0..2, 2), step 2 adds (3, 2).
    np.testing.assert_allclose(coverage_curve([path], (5, 5), 2), np.array([4, 9, 12]) / 25)


def test_free_coverage_degenerate_masks():
    obs = np.ones((3, 3), dtype=bool)
    assert free_coverage_curve([np.array([[1, 1]])], obs, 1).tolist() == [1.0, 1.0]
    reach = np.zeros((3, 3), dtype=bool)
    reach[0, 0] = True
    assert free_coverage_curve([np.array([[1, 1]])], np.zeros((3, 3), bool), 0, reach).tolist() == [1.0]
    with pytest.raises(ValueError):
        free_coverage_curve([np.array([[1, 1]])], np.zeros((3, 3), bool), 0, np.ones((2, 2), bool))


def test_reachable_from():
    reach = reachable_from(wall_map(), [(0, 0)])
    expected = np.zeros((5, 5), dtype=bool)
    expected[:, :2] = True
    np.testing.assert_array_equal(reach, expected)
    # Corner cutting: a diagonal chain of free cells is connected.
    obs = ~np.eye(4, dtype=bool)
    np.testing.assert_array_equal(reachable_from(obs, [(0, 0)]), np.eye(4, dtype=bool))
    # Starts on obstacles or off the map contribute nothing.
    assert not reachable_from(wall_map(), [(0, 2), (9, 9)]).any()
    both = reachable_from(wall_map(), [(0, 0), (4, 4)])
    np.testing.assert_array_equal(both, ~wall_map())


# --------------------------------------------------------------------------- steps_to, targets


def test_steps_to():
    curve = np.array([0.5, 0.95 - 1e-14, 0.99, 1.0])
    assert steps_to(curve, 0.95) == 1  # float-sum tolerance
    assert steps_to(curve, 0.99) == 2
    assert steps_to(curve, 1.0) == 3
    assert steps_to(curve, 0.0) == 0
    assert steps_to(curve, 1.01) is None
    assert steps_to(np.array([0.2, 0.4]), 1.0) is None
    assert isinstance(steps_to(curve, 1.0), int)


def test_targets_found():
    targets = np.array([[0, 0], [4, 4], [2, 1]])
    assert targets_found([HAND], targets, (5, 5), 3) == 2
    assert targets_found([HAND], targets, (5, 5), 1) == 1
    assert targets_found([HAND], np.zeros((0, 2), dtype=int), (5, 5), 3) == 0
    assert targets_found([HAND], [], (5, 5), 3) == 0
    with pytest.raises(ValueError):
        targets_found([HAND], [[5, 5]], (5, 5), 3)


# --------------------------------------------------------------------------- path shape


def test_distance_turns_hand():
    assert path_distance(HAND) == pytest.approx(2 + math.sqrt(2))
    assert path_turns(HAND) == 2  # E -> SE -> S
    assert turn_angle_total(HAND) == pytest.approx(90.0)


def test_stays_and_reversal():
    p = np.array([[0, 0], [0, 1], [0, 1], [0, 2], [0, 1]])  # E, stay, E, W
    assert path_distance(p) == pytest.approx(3.0)
    assert path_turns(p) == 1  # the stay does not break the straight run
    assert turn_angle_total(p) == pytest.approx(180.0)


def test_turn_wrapping():
    # NE (45 deg) -> SE (-45 deg): 90; W -> SW etc. must wrap across +-180.
    p = np.array([[2, 2], [1, 3], [2, 4]])
    assert turn_angle_total(p) == pytest.approx(90.0)
    p = np.array([[2, 4], [1, 3], [2, 2]])  # NW (135) -> SW (-135): 90, not 270
    assert turn_angle_total(p) == pytest.approx(90.0)
    square = np.array([[0, 0], [0, 1], [1, 1], [1, 0], [0, 0]])
    assert path_turns(square) == 3 and turn_angle_total(square) == pytest.approx(270.0)


def test_degenerate_paths():
    for p in (np.zeros((0, 2), dtype=int), np.array([[1, 1]]), np.array([[1, 1], [1, 1]])):
        assert path_distance(p) == 0.0
        assert path_turns(p) == 0
        assert turn_angle_total(p) == 0.0
        assert revisit_rate(p, count_stays=False) == 0.0
    assert revisit_rate(np.array([[1, 1]])) == 0.0
    assert revisit_rate(np.array([[1, 1], [1, 1]])) == 1.0  # a stay is a revisit by default


# --------------------------------------------------------------------------- revisits


def test_revisit_rate_hand():
    p = np.array([[0, 0], [0, 1], [0, 1], [0, 2], [0, 1]])  # new, stay, new, back
    assert revisit_rate(p) == pytest.approx(2 / 4)
    assert revisit_rate(p, count_stays=False) == pytest.approx(1 / 3)
    assert revisit_rate(HAND) == 0.0
    assert revisit_rate(np.array([[0, 0], [0, 1], [0, 0]])) == pytest.approx(0.5)  # back to start


def test_team_revisit_rate_hand():
    r0 = np.array([[0, 0], [0, 1], [0, 2]])
    r1 = np.array([[2, 2], [1, 1], [0, 1]])  # step 2 lands where r0 was at step 1
    assert team_revisit_rate([r0, r1]) == pytest.approx(1 / 4)
    # Landing on another robot's start cell is a revisit.
    assert team_revisit_rate([np.array([[0, 0], [0, 1]]), np.array([[0, 2], [0, 0]])]) == pytest.approx(0.5)
    # Simultaneous arrival at step 1: new for robot 0, a revisit for robot 1.
    tie = [np.array([[0, 0], [1, 1]]), np.array([[2, 2], [1, 1]])]
    assert team_revisit_rate(tie) == pytest.approx(0.5)
    # An empty (never-alive) robot keeps its id slot; a dead robot contributes only its moves.
    assert team_revisit_rate([np.zeros((0, 2), int), r0]) == 0.0
    assert team_revisit_rate([r0, np.array([[0, 0], [1, 0]])]) == pytest.approx(0.0)
    assert team_revisit_rate([]) == 0.0


def test_team_revisit_earlier_step_beats_lower_id():
    # r1 visits (1,1) at step 1, r0 at step 2: r0's visit is the revisit although its id is lower.
    r0 = np.array([[0, 0], [0, 1], [1, 1]])
    r1 = np.array([[2, 2], [1, 1], [2, 1]])
    assert team_revisit_rate([r0, r1]) == pytest.approx(1 / 4)


# --------------------------------------------------------------------------- run metrics / aggregate


def test_run_metrics_hand():
    obs = np.zeros((5, 5), dtype=bool)
    m = run_metrics([HAND], obs, np.array([[0, 0], [4, 4], [2, 1], [3, 3]]), 3)
    assert isinstance(m, RunMetrics)
    assert m.cov == pytest.approx(14 / 25) and m.free_cov == pytest.approx(14 / 25)
    assert m.suc == pytest.approx(3 / 4)
    assert (m.steps_to_95, m.steps_to_99, m.steps_to_100) == (None, None, None)
    assert m.distance == [pytest.approx(2 + math.sqrt(2))]
    assert m.turns == [2]
    assert m.revisit == 0.0


def test_run_metrics_truncates_to_budget_and_reaches_100():
    obs = wall_map()
    reach = reachable_from(obs, [(0, 0)])
    # Sweep down column 0 then back up column 1; reaches all 10 reachable free cells at step 3.
    path = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0], [4, 1], [3, 1]])
    m = run_metrics([path], obs, [], 4, reachable=reach)
    assert m.free_cov == 1.0 and m.steps_to_100 == 3 and m.steps_to_95 == 3
    assert m.suc == 1.0  # no targets: nothing missed
    assert m.distance == [4.0] and m.turns == [0]  # only path[0..4] counts
    total = run_metrics([path], obs, [], 4, reachable=reach, steps_to_curve="total")
    # Column 0 never brings the wall (column 2) into the window: total coverage is 10/25.
    assert total.steps_to_100 is None and total.cov == pytest.approx(10 / 25)
    with pytest.raises(ValueError):
        run_metrics([path], obs, [], 4, steps_to_curve="bogus")  # type: ignore[arg-type]


def _rm(cov, suc, s100=None):
    return RunMetrics(cov, cov, suc, None, None, s100, [], [], 0.0)


def test_aggregate_eq25_by_hand():
    agg = aggregate([_rm(0.9, 1.0), _rm(0.8, 0.5, 10), _rm(1.0, 0.75, 20)])
    assert isinstance(agg, Aggregate)
    assert agg.cov_ave == pytest.approx(0.9)
    # sqrt(((0.9-0.9)^2 + (0.8-0.9)^2 + (1.0-0.9)^2) / (3-1)) = sqrt(0.02/2) = 0.1
    assert agg.std == pytest.approx(0.1)
    assert agg.suc_ave == pytest.approx(0.75)
    assert agg.n == 3
    assert agg.reached_100 == 2
    assert agg.steps_to_100_median == pytest.approx(15.0)
    assert agg.steps_to_100_mean == pytest.approx(15.0)


def test_aggregate_median_vs_mean_and_edge_cases():
    agg = aggregate([_rm(1.0, 1.0, 10), _rm(1.0, 1.0, 11), _rm(1.0, 1.0, 30)])
    assert agg.steps_to_100_median == 11.0 and agg.steps_to_100_mean == pytest.approx(17.0)
    assert agg.std == 0.0
    one = aggregate([_rm(0.7, 0.6)])
    assert one.std == 0.0 and one.n == 1 and one.cov_ave == pytest.approx(0.7)
    assert one.steps_to_100_median is None and one.steps_to_100_mean is None and one.reached_100 == 0
    with pytest.raises(ValueError):
        aggregate([])


def test_aggregate_matches_numpy_sample_std():
    covs = [0.91, 0.95, 0.88, 0.97, 0.93]
    agg = aggregate([_rm(c, c) for c in covs])
    n = len(covs)
    mean = sum(covs) / n
    assert agg.std == pytest.approx(math.sqrt(sum((c - mean) ** 2 for c in covs) / (n - 1)))


# --------------------------------------------------------------------------- properties

MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)]


@st.composite
def scenarios(draw):
    h = draw(st.integers(1, 8))
    w = draw(st.integers(1, 8))
    steps = draw(st.integers(0, 12))
    n = draw(st.integers(0, 4))
    paths = []
    for _ in range(n):
        length = draw(st.integers(0, steps + 3))  # shorter (dead), exact, or longer than budget
        r, c = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
        cells = []
        for _ in range(length):
            cells.append((r, c))
            dr, dc = draw(st.sampled_from(MOVES))
            r, c = min(max(r + dr, 0), h - 1), min(max(c + dc, 0), w - 1)
        paths.append(np.array(cells, dtype=np.int64).reshape(-1, 2))
    obstacles = np.array(draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w))).reshape(h, w)
    return (h, w), steps, paths, obstacles


@settings(max_examples=200, deadline=None)
@given(scenarios())
def test_property_searched_after_matches_brute_force(sc):
    shape, steps, paths, _ = sc
    np.testing.assert_array_equal(searched_after(paths, shape, steps), brute_searched_after(paths, shape, steps))


@settings(max_examples=200, deadline=None)
@given(scenarios())
def test_property_coverage_curve(sc):
    shape, steps, paths, obstacles = sc
    curve = coverage_curve(paths, shape, steps)
    first = searched_after(paths, shape, steps)
    assert curve.shape == (steps + 1,)
    assert np.all(np.diff(curve) >= 0)
    assert np.all((curve >= 0) & (curve <= 1))
    for k in range(steps + 1):
        assert curve[k] == pytest.approx(np.count_nonzero((first >= 0) & (first <= k)) / first.size)
    free = free_coverage_curve(paths, obstacles, steps)
    assert free.shape == (steps + 1,)
    assert np.all(np.diff(free) >= 0) and np.all((free >= 0) & (free <= 1 + 1e-12))


@settings(max_examples=100, deadline=None)
@given(scenarios())
def test_property_team_is_min_of_individuals(sc):
    shape, steps, paths, _ = sc
    team = searched_after(paths, shape, steps)
    big = steps + 1
    expect = np.full(shape, big)
    for p in paths:
        f = searched_after([p], shape, steps)
        expect = np.minimum(expect, np.where(f < 0, big, f))
    np.testing.assert_array_equal(team, np.where(expect == big, -1, expect))


@settings(max_examples=100, deadline=None)
@given(scenarios())
def test_property_path_metrics_bounds(sc):
    _, _, paths, _ = sc
    for p in paths:
        moves = max(len(p) - 1, 0)
        real_moves = moves - _stays(p)
        assert real_moves - 1e-9 <= path_distance(p) <= real_moves * math.sqrt(2) + 1e-9
        assert 0 <= path_turns(p) <= max(real_moves - 1, 0)
        assert 0.0 <= turn_angle_total(p) <= 180.0 * path_turns(p) + 1e-9
        assert 0.0 <= revisit_rate(p) <= 1.0
        assert revisit_rate(p) == team_revisit_rate([p])
    assert 0.0 <= team_revisit_rate(paths) <= 1.0


def _stays(p):
    """Number of steps on which the robot did not move."""
    return int(np.count_nonzero(np.all(np.diff(p, axis=0) == 0, axis=1))) if len(p) > 1 else 0


@settings(max_examples=100, deadline=None)
@given(scenarios())
def test_property_team_revisits_at_least_own(sc):
    # Every own revisit is also a team revisit, so the team count dominates the sum of own counts.
    _, _, paths, _ = sc
    moves = [max(len(p) - 1, 0) for p in paths]
    total = sum(moves)
    if total == 0:
        return
    own = sum(revisit_rate(p) * m for p, m in zip(paths, moves))
    assert team_revisit_rate(paths) * total >= own - 1e-9
