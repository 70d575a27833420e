"""Behaviour of the `frontier` baseline on small crafted beliefs (the generic planner contract --
legality, determinism, no collisions -- is checked by the shared contract suite; the goal choice
itself by tests/swarm/core/test_frontier_search.py)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from swarm.core.belief import Belief
from swarm.core.cooperation import Token, legal_moves
from swarm.core.geometry import DIRECTIONS
from swarm.planners import DecisionContext, PlannerConfig, make_planner, take_turn
from swarm.planners.frontier import GOALS_KEY, FrontierPlanner
from world.scenario import build_scenario
from tests.swarm.core.test_frontier_search import goal_of
from tests.swarm.planners.beliefs import belief
from swarm.sim import simulate


def reference_distance(b: Belief, start: tuple[int, int], goal: tuple[int, int]) -> int:
    """Plain-Python 8-connected BFS over searched free cells (an independent check)."""
    from collections import deque

    h, w = b.shape
    dist = {start: 0}
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr, dc in DIRECTIONS.tolist():
            n = (r + dr, c + dc)
            if 0 <= n[0] < h and 0 <= n[1] < w and n not in dist and b.searched[n] and not b.obstacle[n]:
                dist[n] = dist[(r, c)] + 1
                queue.append(n)
    return dist[goal]


def turn(planner, b: Belief, positions: list[tuple[int, int]], robot: int, token: Token,
         memory: dict | None = None, step: int = 0, seed: int = 0):
    ctx = DecisionContext(robot, step, seed, np.array(positions), b, None, {} if memory is None else memory)
    return take_turn(planner, ctx, token), ctx


def test_goes_for_the_nearest_frontier() -> None:
    # unsearched strips at the far left (cols 0-1) and the right edge (cols 12-14); robot at col 8
    b = belief((9, 15), [(slice(None), slice(0, 2)), (slice(None), slice(12, 15))])
    planner = FrontierPlanner()
    token = Token(0, [0])
    d, _ = turn(planner, b, [(4, 8)], 0, token)
    assert DIRECTIONS[d.heading][1] == 1  # eastwards
    gr, gc = token.extra[GOALS_KEY][0]
    assert gc == 11  # the searched cell next to the strip, where the window reaches it


def test_discount_sends_the_second_robot_elsewhere() -> None:
    # a small unsearched pocket to the west, a whole unsearched column to the east; both robots
    # are nearer the pocket
    b = belief((9, 17), [(slice(3, 6), slice(0, 1)), (slice(None), slice(16, 17))])
    positions = [(4, 7), (5, 7)]
    planner = FrontierPlanner()
    token = Token(0, [0, 1])
    turn(planner, b, positions, 0, token)
    d1, _ = turn(planner, b, positions, 1, token)
    (g0r, g0c), (g1r, g1c) = token.extra[GOALS_KEY]
    assert (g0r, g0c) == (4, 1) and g1c == 15
    assert DIRECTIONS[d1.heading][1] == 1
    # without the first robot's goal the second would have gone west too
    assert goal_of(b, positions[1]) == (4, 1)


def test_plans_around_a_wall() -> None:
    # a wall in col 4 from row 0 to row 7; the only way east is below it
    walls = [(r, 4) for r in range(8)]
    b = belief((10, 9), [(slice(0, 3), slice(7, 9))], walls)
    planner = FrontierPlanner()
    token = Token(0, [0])
    d, _ = turn(planner, b, [(1, 2)], 0, token)
    assert DIRECTIONS[d.heading][0] == 1  # goes south, towards the gap
    path = d.path
    cells = [(1, 2), *path]
    assert all(max(abs(a[0] - b_[0]), abs(a[1] - b_[1])) == 1 for a, b_ in zip(cells, cells[1:]))
    assert not any(b.obstacle[c] for c in path)
    assert list(path[-1]) == token.extra[GOALS_KEY][0]
    assert len(path) == reference_distance(b, (1, 2), path[-1])  # a shortest route


def test_blocked_shortest_move_still_legal() -> None:
    # the frontier is due east; a robot earlier in the order has taken the eastward cell
    b = belief((7, 9), [(slice(None), slice(7, 9))])
    planner = FrontierPlanner()
    token = Token(0, [1, 0])
    token.decided[1] = (3, 4)
    d, ctx = turn(planner, b, [(3, 3), (2, 4)], 0, token)
    legal = legal_moves(b.obstacle, ctx.positions, 0, Token(0, [1, 0], decided={1: (3, 4)}))
    assert legal[d.heading] and d.heading != 0
    assert DIRECTIONS[d.heading][1] == 1  # still eastwards (NE or SE)


def test_nothing_left_to_sense_is_a_legal_move() -> None:
    b = belief((5, 5))
    d, _ = turn(FrontierPlanner(), b, [(2, 2)], 0, Token(0, [0]))
    assert d.heading is not None


def test_boxed_in_stays() -> None:
    walls = [(r, c) for r in range(3) for c in range(3) if (r, c) != (1, 1)]
    b = belief((3, 3), walls=walls)
    d, _ = turn(FrontierPlanner(), b, [(1, 1)], 0, Token(0, [0]))
    assert d.heading is None


def test_token_and_memory_stay_serialisable() -> None:
    b = belief((9, 17), [(slice(None), slice(0, 1)), (slice(None), slice(16, 17))])
    positions = [(4, 7), (5, 7), (2, 9)]
    token = Token(0, [0, 1, 2])
    memories = [{}, {}, {}]
    for r in range(3):
        turn(FrontierPlanner(), b, positions, r, token, memories[r])
    assert msgpack.unpackb(msgpack.packb(token.extra)) == token.extra
    for m in memories:
        msgpack.packb(m)
    assert all(isinstance(v, int) for g in token.extra[GOALS_KEY] for v in g)


def test_rejects_unknown_options() -> None:
    with pytest.raises(ValueError, match="gamma"):  # at construction, not at the first decision
        make_planner("frontier", PlannerConfig(options={"frontier": {"gamma": 1}}))


def test_covers_most_of_a_generated_map() -> None:
    out = simulate(build_scenario("random:20x20:seed=3", robots=4, seed=2), "frontier")
    rnd = simulate(build_scenario("random:20x20:seed=3", robots=4, seed=2), "random")
    assert out.result.coverage[-1] >= 0.9 > rnd.result.coverage[-1]
