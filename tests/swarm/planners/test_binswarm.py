"""Behaviour of the project's own `binswarm` planner (the generic contract -- legality,
determinism, no collisions -- is checked by the shared contract suite; `swarm launch` equal to
`swarm sim` by tests/swarm/test_supervisor.py)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.belief import Belief
from swarm.core.cooperation import Token
from swarm.core.metrics import steps_to
from swarm.planners import DecisionContext, PlannerConfig, make_planner, take_turn
from swarm.planners.binswarm import (MEMORY_KEY, PLAN_KEY, BinswarmParams, LazySearch, RoutePlan,
                                     repair_viewpoints)
from swarm.core.frontier_search import BeliefGrid
from swarm.core.grid import Search, wavefront
from swarm.core.routing import Geometry
from world.scenario import build_scenario
from swarm.sim import RobotState, decide_step, simulate

# (map, robots, seed, the paper-like step limit): small, fixed instances
REGRESSION = [("random:20x20:seed=1001", 4, 1, 45), ("random:20x20:seed=1002", 4, 2, 45),
              ("random:20x20:seed=1005", 4, 5, 45), ("random:24x24:seed=12", 3, 1, 70),
              ("random:30x20:seed=4", 4, 3, 70), ("random:16x16:seed=8", 2, 0, 45)]


def run(spec: str, robots: int, seed: int, steps: int, algorithm: str = "binswarm", **options):
    scenario = build_scenario(spec, robots=robots, seed=seed, steps=steps)
    config = PlannerConfig(options={"binswarm": options} if options else {})
    return simulate(scenario, algorithm, config).result


@pytest.mark.parametrize("spec,robots,seed,limit", REGRESSION)
def test_ahead_of_frontier(spec, robots, seed, limit):
    """The issue's promise on a handful of fixed instances: all cells searched sooner than the
    coordinated frontier baseline, and at least as much covered at the step limit."""
    mine, theirs = run(spec, robots, seed, 3 * limit), run(spec, robots, seed, 3 * limit, "frontier")
    s_mine, s_theirs = steps_to(mine.coverage, 1.0), steps_to(theirs.coverage, 1.0)
    assert s_mine is not None
    assert s_theirs is None or s_mine < s_theirs
    assert mine.coverage[limit] >= theirs.coverage[limit]


def test_budget_mode_covers_more_by_a_short_budget():
    """Two robots, 45 steps on 20x20: too short for everything, so the routes are trimmed to what
    pays most by the limit (Table III, N = 2)."""
    specs = [(f"random:20x20:seed={1000 + i}", i) for i in range(3)]
    aware = [run(s, 2, i, 45).coverage[-1] for s, i in specs]
    blind = [run(s, 2, i, 45, budget_aware=False).coverage[-1] for s, i in specs]
    assert sum(aware) > sum(blind)


def test_later_robots_follow_the_plan_in_the_token():
    scenario = build_scenario("random:20x20:seed=3", robots=3, seed=0, steps=45)
    planner = make_planner("binswarm")
    robots = [RobotState(i, Belief.empty(scenario.grid.obstacles.shape)) for i in range(3)]
    for state in robots:  # every robot has sensed its start window
        for r, c in scenario.starts:
            state.belief.searched[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = True
    token, _, _ = decide_step(planner, robots, np.asarray(scenario.starts), 0, 0, budget=45)
    sent = RoutePlan.from_msg(token.extra[PLAN_KEY], 3, (20 + 2) * (20 + 2))
    assert sent is not None and sent.step == 0
    assert all(state.memory[MEMORY_KEY]["plan"] == sent for state in robots)
    msgpack.packb(token.extra)  # what travels on the bus


@pytest.mark.parametrize("size,replanning_steps", [(20, [0, 1, 2, 3, 4, 5]), (40, [0, 3])])
def test_the_token_carries_a_plan_at_the_map_sizes_cadence(size, replanning_steps):
    scenario = build_scenario(f"random:{size}x{size}:seed=3", robots=3, seed=0, steps=45)
    planner = make_planner("binswarm")
    robots = [RobotState(i, Belief.empty(scenario.grid.obstacles.shape)) for i in range(3)]
    for state in robots:
        for r, c in scenario.starts:
            state.belief.searched[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = True
    sent = [step for step in range(6)
            if PLAN_KEY in decide_step(planner, robots, np.asarray(scenario.starts), step, 0, budget=135)[0].extra]
    assert sent == replanning_steps


def test_route_plan_round_trip_and_garbage():
    plan = RoutePlan(4, ((30, 31), (50,)), ((5, 6), (7,)), True)
    assert RoutePlan.from_msg(msgpack.unpackb(msgpack.packb(plan.to_msg())), 2, 100) == plan
    bad = [None, 7, {}, {"step": 1}, {"step": "x", "routes": [], "eta": []},
           {"step": 1, "routes": [[1]], "eta": [[1]]},  # one route for two robots
           {"step": 1, "routes": [[1], [2]], "eta": [[1], []]},  # eta does not match
           {"step": 1, "routes": [[1], [500]], "eta": [[1], [2]]},  # off the map
           {"step": 1, "routes": [["a"], [2]], "eta": [[1], [2]]}]
    assert all(RoutePlan.from_msg(m, 2, 100) is None for m in bad)


def _context(robot: int, memory: dict, step: int = 1) -> tuple[DecisionContext, Token]:
    b = Belief.empty((12, 12))
    b.searched[:4, :4] = True
    positions = np.array([[1, 1], [2, 2]])
    return DecisionContext(robot, step, 0, positions, b, None, memory, 30), Token(step, [robot, 1 - robot])


@pytest.mark.parametrize("left,wide", [(3, True), (40, False)])
def test_the_end_game_weighs_lane_plans_too(monkeypatch, left, wide):
    """With few viewpoints left (the end game) re-plans are cheap, so fresh plans come from the
    wide viewpoint sets as in budget mode; before that, from the usual ones."""
    import swarm.planners.binswarm as binswarm

    kinds_seen = []
    real = binswarm.candidates

    def spy(geo, previous, with_fresh, params, kinds):
        kinds_seen.append(kinds)
        return real(geo, previous, with_fresh, params, kinds)

    monkeypatch.setattr(binswarm, "candidates", spy)
    ctx, _ = _context(0, {})
    ctx.budget = None
    route = tuple(range(100, 100 + left))  # flat indices of the padded 12x12 map (196 cells)
    previous = RoutePlan(0, (route, ()), (tuple(range(1, left + 1)), ()))
    binswarm.make_plan(ctx, previous, BinswarmParams())
    assert kinds_seen == [("greedy", "lanes") if wide else ("greedy",)]


def test_garbage_plan_in_a_token_is_ignored():
    """A malformed plan (a bug or a forged token) must not crash a robot: it plans alone."""
    planner = make_planner("binswarm")
    ctx, token = _context(1, {})
    token.decided[0] = (2, 3)  # robot 0 went first, so this robot does not re-plan itself
    token.extra[PLAN_KEY] = {"step": 1, "routes": [[10 ** 9]], "eta": [[0]]}
    decision = take_turn(planner, ctx, token)
    assert decision.heading is not None
    assert ctx.memory[MEMORY_KEY]["plan"].step == 1  # its own plan of this step


def test_params_are_checked():
    with pytest.raises(ValueError, match="unknown option"):
        BinswarmParams.from_options({"binswarm": {"nope": 1}})
    with pytest.raises(ValueError, match="replan_every"):
        BinswarmParams.from_options({"binswarm": {"replan_every": -1}})
    with pytest.raises(ValueError, match="replan_cells"):
        BinswarmParams.from_options({"binswarm": {"replan_cells": 0}})


def test_the_replanning_cadence_follows_the_map_size():
    params = BinswarmParams()
    assert [params.replan_interval(w * h) for w, h in ((20, 20), (40, 20), (40, 30), (40, 40))] == [1, 1, 2, 3]
    assert BinswarmParams(replan_every=7).replan_interval(400) == 7  # a fixed cadence overrides it
    with pytest.raises(ValueError, match="viewpoint set"):
        BinswarmParams.from_options({"binswarm": {"viewpoints": "spiral"}})
    with pytest.raises(ValueError, match="viewpoint set"):
        BinswarmParams.from_options({"binswarm": {"wide_viewpoints": "greedy,spiral"}})


def test_large_maps_fall_back_to_frontier_decisions():
    a = run("random:20x20:seed=2", 3, 1, 30, max_cells=100)
    scenario = build_scenario("random:20x20:seed=2", robots=3, seed=1, steps=30)
    b = simulate(scenario, "frontier").result
    assert a.paths == b.paths


def test_repair_keeps_every_cell_covered():
    """After repair every cell still to cover lies in the window of some viewpoint, and no
    viewpoint is an obstacle or senses nothing."""
    rng = np.random.default_rng(5)
    obstacles = rng.random((15, 15)) < 0.15
    searched = np.zeros((15, 15), bool)
    searched[:6] = True
    obstacles[0, 0] = obstacles[14, 14] = False
    geo = Geometry(obstacles & searched, np.array([[0, 0], [14, 14]]), searched)
    old = [[geo.flat((r, c)) for r in range(1, 15, 3) for c in (1, 7)], [geo.flat((3, 3)), geo.flat((12, 12))]]
    kept, extra = repair_viewpoints(geo, old)
    covered = np.zeros(geo.size, bool)
    for v in [v for r in kept for v in r] + extra:
        assert geo.passable[v] and geo.need[v + geo.window].any()
        covered[v + geo.window] = True
    assert not (geo.need & ~covered).any()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10 ** 6), st.integers(3, 14), st.integers(3, 14))
def test_lazy_search_agrees_with_the_full_search(seed, h, w):
    rng = np.random.default_rng(seed)
    searched = rng.random((h, w)) < 0.5
    obstacle = (rng.random((h, w)) < 0.25) & searched
    obstacle[0, 0] = False
    grid = BeliefGrid(searched, obstacle, True)
    full = Search.empty(grid.size)
    for _ in wavefront(grid, grid.flat((0, 0)), full):
        pass
    lazy = LazySearch(grid, grid.flat((0, 0)))
    for cell in rng.permutation(grid.passable.size)[:20]:
        assert lazy.distance(int(cell)) == full.dist[cell]
        if full.dist[cell] >= 0:
            assert lazy.search.first[cell] == full.first[cell]


def test_an_absent_robot_gets_no_viewpoints():
    """A robot out of the step's order (dead, or counted out) keeps no share of the search: the
    present robots' routes cover every cell still to cover."""
    scenario = build_scenario("random:20x20:seed=3", robots=3, seed=0, steps=45)
    planner = make_planner("binswarm")
    robots = [RobotState(i, Belief.empty(scenario.grid.obstacles.shape)) for i in range(3)]
    alive = np.array([True, False, True])
    token, _, _ = decide_step(planner, robots, np.asarray(scenario.starts), 0, 0, alive=alive, budget=1000)
    plan = RoutePlan.from_msg(token.extra[PLAN_KEY], 3, 22 * 22)
    assert plan.routes[1] == () and plan.routes[0] and plan.routes[2]
    geo = Geometry(robots[0].belief.obstacle, np.asarray(scenario.starts)[[0, 2]], robots[0].belief.searched)
    covered = np.zeros(geo.size, bool)
    for v in plan.routes[0] + plan.routes[2]:
        covered[v + geo.window] = True
    covered[geo.starts[:, None] + geo.window[None, :]] = True
    assert not (geo.need & ~covered).any()


def test_prepare_compiles_the_kernels_in_a_fresh_process():
    """What the supervisor calls before starting the robots: afterwards every kernel is compiled,
    and a second process (a robot) loads them from the on-disk cache instead of compiling."""
    import subprocess
    import sys

    kernels = ("('bfs_fields', 'greedy_cover', 'prune', 'nearest_neighbour', 'smallest_cut', 'search', "
               "'rehearse', 'move', 'trim', 'assign')")
    compiled = ("from swarm.planners import planner_class; from swarm.core import route_kernels as K; "
                "planner_class('binswarm').prepare(); planner_class('proposed').prepare(); "
                f"print(all(len(getattr(K, f).signatures) == 1 for f in {kernels}))")
    cached = ("from swarm.planners import planner_class; from swarm.core import route_kernels as K; "
              "planner_class('binswarm').prepare(); "
              f"print(all(sum(getattr(K, f).stats.cache_hits.values()) == 1 for f in {kernels}))")
    for code in (compiled, cached):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip() == "True"


def test_above_max_cells_it_decides_as_the_frontier_planner():
    """The fallback on maps too large for routing is the coordinated-frontier decision with the
    config's ``frontier`` knobs: the same headings, paths and token goals as the frontier planner."""
    scenario = build_scenario("random:20x20:seed=3", robots=3, seed=4, steps=40)
    options = {"binswarm": {"max_cells": 100}, "frontier": {"beta": 0.3, "discount_radius": 3.0}}
    mine = simulate(scenario, "binswarm", PlannerConfig(options=options))
    theirs = simulate(scenario, "frontier", PlannerConfig(options=options))
    assert mine.result.paths == theirs.result.paths
    assert [r.planned for r in mine.records] == [r.planned for r in theirs.records]
    with pytest.raises(ValueError, match="frontier"):
        make_planner("binswarm", PlannerConfig(options={"frontier": {"gamma": 1}}))
