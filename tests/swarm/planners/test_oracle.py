"""The known-map `oracle`: a plan that covers everything, no slower than frontier, never faster than
the naive bound, followed exactly at run time (legality and determinism: the contract suite)."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from swarm.core.belief import Belief
from swarm.core.cooperation import Token
from swarm.core.metrics import steps_to
from swarm.planners import DecisionContext, PlannerConfig, make_planner, planner_class
from swarm.planners.oracle import OracleParams, OraclePlanner, build_plan, naive_bound
from swarm.core.routing import Geometry, RouteSearch, distance_fields, split_tour, viewpoint_sets
from world.scenario import build_scenario
from swarm.sim import simulate
from world.maps import GridMap

SMALL = [("random:12x12:seed=3", 2, 1), ("random:16x16:seed=7", 3, 2), ("random:20x20:seed=1004", 4, 4)]


def scenario(spec: str, robots: int, seed: int, steps: int = 150):
    return build_scenario(spec, robots=robots, seed=seed, steps=steps)


def steps_to_all(result) -> int | None:
    return steps_to(result.coverage, 1.0)


def test_naive_bound():
    assert naive_bound(400, 4) == 19 and naive_bound(1600, 4) == 79  # the 20x20 / 40x40 numbers
    assert naive_bound(20, 4) == 0 and naive_bound(10, 1) == 1


def test_identity_and_options():
    cls = planner_class("oracle")
    assert cls is OraclePlanner and cls.name == "oracle"
    assert cls.distributed is False and cls.reads_budget is True
    with pytest.raises(ValueError, match="oracle"):
        make_planner("oracle", PlannerConfig(options={"oracle": {"nonesuch": 1}}))
    with pytest.raises(ValueError, match="viewpoint set"):
        make_planner("oracle", PlannerConfig(options={"oracle": {"viewpoints": "greedy,spiral"}}))


def test_decide_needs_the_ground_truth():
    b = Belief.empty((5, 5))
    ctx = DecisionContext(0, 0, 0, np.array([[2, 2]]), b, None, {})
    with pytest.raises(RuntimeError, match="bind_ground_truth"):
        OraclePlanner().decide(ctx, Token(0, [0]), np.ones(8, bool))


@pytest.mark.parametrize("spec, robots, seed", SMALL)
def test_covers_every_cell_as_rehearsed(spec, robots, seed):
    """Full coverage, exactly when the planner's own rehearsal says, and no faster than the bound."""
    sc = scenario(spec, robots, seed)
    planner = make_planner("oracle")
    result = simulate(sc, planner=planner).result
    done = steps_to_all(result)
    assert done is not None, "the oracle left cells unsearched"
    assert done == planner.rehearsal.makespan == planner.info["makespan"]
    cells = sc.grid.obstacles.size  # generated maps: every cell is one to cover
    assert [round(c * cells) for c in result.coverage[:done + 1]] == planner.rehearsal.curve
    assert done >= naive_bound(sc.grid.obstacles.size, robots)
    assert not planner.info["budget_mode"]


@pytest.mark.parametrize("spec, robots, seed", SMALL)
def test_no_slower_than_frontier(spec, robots, seed):
    sc = scenario(spec, robots, seed)
    oracle = steps_to_all(simulate(sc, "oracle").result)
    frontier = steps_to_all(simulate(sc, "frontier").result)
    assert oracle is not None and (frontier is None or oracle <= frontier)


def test_every_viewpoint_once_and_sets_cover():
    sc = scenario("random:16x16:seed=7", 3, 2)
    geo = Geometry(sc.grid.obstacles, sc.starts)
    for name, vs in viewpoint_sets(geo, ("greedy", "lanes")):
        covered = np.zeros(geo.size, bool)
        for v in vs:
            assert geo.passable[v], name
            covered[v + geo.window] = True
        assert not (geo.need & ~covered).any(), f"{name} leaves cells uncovered"
    plan, _, _ = build_plan(sc.grid.obstacles, sc.starts, sc.seed, 200, OracleParams())
    flat = [v for r in plan.routes for v in r]
    assert len(flat) == len(set(flat))


def test_distance_fields_match_a_plain_bfs():
    obstacles = np.zeros((7, 9), bool)
    obstacles[3, 1:8] = True
    obstacles[1:3, 5] = True
    grid = GridMap(obstacles, "wall")
    starts = np.array([[0, 0], [6, 8]])
    geo = Geometry(grid.obstacles, starts)
    sources = np.array([geo.flat((0, 0)), geo.flat((6, 8)), geo.flat((2, 6))])
    dist = distance_fields(geo, sources)
    for s, src in enumerate(sources):
        ref = {geo.cell(src): 0}
        queue = deque([geo.cell(src)])
        while queue:
            r, c = queue.popleft()
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    n = (r + dr, c + dc)
                    if 0 <= n[0] < 7 and 0 <= n[1] < 9 and not obstacles[n] and n not in ref:
                        ref[n] = ref[(r, c)] + 1
                        queue.append(n)
        for cell, d in ref.items():
            assert dist[s, geo.flat(cell)] == d


def test_route_search_keeps_every_node_and_improves():
    rng = np.random.default_rng(0)
    pts = rng.integers(0, 30, size=(40, 2))
    matrix = np.abs(pts[:, None, :] - pts[None, :, :]).max(axis=2)  # Chebyshev: moves on an open grid
    search = RouteSearch(matrix, 3, 200_000)
    routes = search.solve()
    assert sorted(v for r in routes for v in r) == list(range(3, 40))
    lengths = [search.length(i, r) for i, r in enumerate(routes)]
    cut = split_tour(matrix, 3, list(range(3, 40)))
    assert max(lengths) <= max(search.length(i, r) for i, r in enumerate(cut))
    assert search.evals <= 200_000 + len(matrix) ** 2


def test_budget_aware_covers_at_least_as_much_by_the_budget():
    spec, robots, seed, budget = "random:20x20:seed=1001", 2, 1, 30
    full = simulate(scenario(spec, robots, seed, 200), "oracle").result
    planner = make_planner("oracle")
    short = simulate(scenario(spec, robots, seed, budget), planner=planner).result
    assert planner.info["budget_mode"]
    assert short.coverage[budget] >= full.coverage[budget]
    assert short.coverage[budget] == pytest.approx(planner.info["covered_by_budget"] / 400)


def test_plan_does_not_depend_on_the_machine():
    """The local search stops after a number of evaluations, not a time: same plan every time."""
    sc = scenario("random:16x16:seed=7", 3, 2)
    a, _, _ = build_plan(sc.grid.obstacles, sc.starts, sc.seed, 150, OracleParams())
    from swarm.planners import oracle as module

    module._CACHE.clear()
    b, _, _ = build_plan(sc.grid.obstacles, sc.starts, sc.seed, 150, OracleParams())
    assert a.routes == b.routes


def test_sim_runs_it_and_launch_refuses_it(tmp_path, capsys):
    from swarm.cli import main

    out = tmp_path / "run.json"
    assert main(["sim", "--algorithm", "oracle", "--no-files", "--json", str(out)]) == 0
    assert out.is_file() and '"algorithm": "oracle"' in out.read_text()
    capsys.readouterr()
    assert main(["launch", "--algorithm", "oracle", "--no-files"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "oracle" in err and "Traceback" not in err


def test_the_ground_truth_comes_through_the_declared_hook():
    """The simulator hands the true map over through Planner.bind_ground_truth: the oracle plans
    on it, and it is a no-op for every planner that does not read the ground truth."""
    from swarm.planners import ALGORITHMS
    from swarm.sim import bind_ground_truth

    readers = {name for name in ALGORITHMS if planner_class(name).reads_ground_truth}
    assert readers == {"oracle"} and all(not planner_class(name).distributed for name in readers)
    sc = scenario("random:12x12:seed=3", 2, 1, 60)
    planner = make_planner("oracle")
    bind_ground_truth(planner, sc)
    expected, _, _ = build_plan(sc.grid.obstacles, sc.starts, sc.seed, sc.steps, OracleParams())
    assert planner.plan.routes == expected.routes and planner.info["budget"] == 60
    frontier = make_planner("frontier")
    bind_ground_truth(frontier, sc)  # the declared default: nothing happens
    assert not hasattr(frontier, "plan")
