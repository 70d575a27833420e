"""swarm.core.frontier_search: the coordinated-frontier goal choice and its discount on crafted
beliefs (the planner around it: tests/swarm/planners/test_frontier.py)."""

from __future__ import annotations

import numpy as np

from swarm.core.belief import Belief
from swarm.core.frontier_search import BeliefGrid, FrontierParams, best_goal, discount
from swarm.core.grid import Search
from tests.swarm.planners.beliefs import belief


def goal_of(b: Belief, cell: tuple[int, int], goals=(), **options) -> tuple[int, int]:
    params = FrontierParams(**options)
    grid = BeliefGrid(b.searched, b.obstacle, params.unknown_traversable)
    goal = best_goal(grid, grid.flat(cell), list(goals), params, Search.empty(grid.size),
                     lambda: np.random.default_rng(0))
    assert goal is not None
    return grid.cell(goal.index)


def test_prefers_bigger_gain_at_equal_distance() -> None:
    # two goals 4 moves away: one would sense 3 cells, the other a single cell
    b = belief((11, 11), [(slice(0, 1), slice(4, 7)), (slice(10, 11), slice(5, 6))])
    assert goal_of(b, (5, 5)) == (1, 5)
    b2 = belief((11, 11), [(slice(0, 1), slice(5, 6)), (slice(10, 11), slice(4, 7))])
    assert goal_of(b2, (5, 5)) == (9, 5)


def test_discount_is_linear_and_vanishes_at_the_radius() -> None:
    cells = np.array([[0, 0], [0, 2], [0, 4], [0, 9]])
    np.testing.assert_allclose(discount(cells, [[0, 0]], 4.0), [1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(discount(cells, [[0, 0], [0, 4]], 4.0), [1.0, 1.0, 1.0, 0.0])
    assert discount(cells, [], 4.0).tolist() == [0.0] * 4


def test_optimistic_planning_aims_into_unsearched_space() -> None:
    # over known free cells the goal is the last searched column; through unknown space it is a
    # cell inside the unsearched block whose whole window is unsearched
    b = belief((5, 12), [(slice(0, 5), slice(6, 12))])
    assert goal_of(b, (2, 1), unknown_traversable=False)[1] == 5
    r, c = goal_of(b, (2, 1), unknown_traversable=True)
    assert c >= 7 and not b.searched[r, c]


def test_the_grid_counts_what_each_cell_would_sense():
    b = belief((4, 5), [(slice(0, 1), slice(None))], [(2, 2)])
    grid = BeliefGrid(b.searched, b.obstacle, False)
    assert grid.gain(np.array([grid.flat((1, 0)), grid.flat((1, 2)), grid.flat((3, 4))])).tolist() == [2, 3, 0]
    assert not grid.passable[grid.flat((0, 1))] and not grid.passable[grid.flat((2, 2))]
    assert BeliefGrid(b.searched, b.obstacle, True).passable[grid.flat((0, 1))]
