"""The contract every planner must pass (PettingZoo-style): adding a planner means passing this."""

import numpy as np
import pytest

from swarm.core.metrics import coverage_curve, targets_found
from swarm.planners import ALGORITHMS, DISTRIBUTED, REGISTRY, make_planner, planner_class
from world.scenario import build_scenario
from swarm.sim import simulate
from world.maps import GridMap

ALL = ALGORITHMS


def crowded() -> GridMap:
    """A 6x6 room with a wall and a one-cell door, crowded with robots: collisions are likely."""
    obstacles = np.zeros((6, 6), bool)
    obstacles[3, :] = True
    obstacles[3, 2] = False
    return GridMap(obstacles, "crowded")


SCENARIOS = {
    "generated-20x20": lambda: build_scenario("random:20x20:seed=5", robots=5, seed=3, steps=30),
    "generated-40x20": lambda: build_scenario("random:40x20:seed=2", robots=3, seed=1, steps=40),
    "crowded": lambda: build_scenario(grid=crowded(), robots=8, seed=2, steps=25, targets=3),
}


def assert_legal(scenario, result):
    obstacles = scenario.grid.obstacles
    h, w = obstacles.shape
    paths = result.path_arrays()
    assert all(len(p) == scenario.steps + 1 for p in paths)
    assert all(np.array_equal(p[0], s) for p, s in zip(paths, scenario.starts))
    stacked = np.stack(paths)  # (N, K+1, 2)
    for k in range(1, scenario.steps + 1):
        prev, cur = stacked[:, k - 1], stacked[:, k]
        assert np.abs(cur - prev).max() <= 1, f"non-Moore move at step {k}"
        assert ((cur >= 0) & (cur < (h, w))).all()
        assert not obstacles[cur[:, 0], cur[:, 1]].any(), f"robot on an obstacle at step {k}"
        assert len({tuple(c) for c in cur}) == len(cur), f"two robots on one cell at step {k}"
        for i in range(len(cur)):
            for j in range(i + 1, len(cur)):
                swap = tuple(cur[i]) == tuple(prev[j]) and tuple(cur[j]) == tuple(prev[i]) and tuple(cur[i]) != tuple(cur[j])
                assert not swap, f"robots {i} and {j} swapped at step {k}"


@pytest.mark.parametrize("scenario_name", SCENARIOS)
@pytest.mark.parametrize("algorithm", ALL)
def test_planner_contract(algorithm, scenario_name, caplog):
    scenario = SCENARIOS[scenario_name]()
    first = simulate(scenario, algorithm).result
    assert_legal(scenario, first)
    assert not [r for r in caplog.records if "refused" in r.getMessage()], "the world refused a planned move"
    # Deterministic under a seed, with separate belief copies (as in the real swarm) too.
    again = simulate(scenario, algorithm, separate_beliefs=True).result
    assert again.paths == first.paths
    # The result's coverage and targets agree with an independent recomputation from the paths.
    shape = scenario.grid.obstacles.shape
    assert np.allclose(first.coverage, coverage_curve(first.path_arrays(), shape, scenario.steps))
    assert first.targets_found == targets_found(first.path_arrays(), scenario.targets, shape, scenario.steps)
    # Robots stay only when boxed in: on the open generated maps, nobody stays.
    if scenario_name != "crowded":
        moves = np.abs(np.diff(np.stack(first.path_arrays()), axis=1)).max(axis=2)
        assert moves.min() == 1


@pytest.mark.parametrize("algorithm", ALL)
def test_the_seed_drives_the_run(algorithm):
    sa = build_scenario("random:20x20:seed=5", robots=3, seed=1, steps=20)
    sb = build_scenario("random:20x20:seed=5", robots=3, seed=2, steps=20, starts=sa.starts)
    a, b = simulate(sa, algorithm).result, simulate(sb, algorithm).result
    assert a.targets != b.targets
    if algorithm == "random":
        assert a.paths != b.paths


def test_every_registered_planner_is_constructible_and_named():
    for name in REGISTRY:
        assert make_planner(name).name == name


def test_the_distributed_list_is_the_classes():
    """`swarm launch --help` lists DISTRIBUTED without importing the planners: it must match them."""
    assert DISTRIBUTED == tuple(n for n in ALGORITHMS if planner_class(n).distributed)


def test_a_planner_with_nothing_to_compile_prepares_silently_and_one_with_kernels_tells():
    said: list[str] = []
    planner_class("proposed").prepare_telling(said.append)
    assert said == []
    binswarm = planner_class("binswarm")
    binswarm.prepare_telling(said.append)
    if binswarm.prepared():  # the kernels are in the on-disk cache (any run after the first)
        assert said == []
    else:  # pragma: no cover - the first run of a checkout
        assert said[0].startswith("compiling binswarm's kernels") and said[-1] == "\n"
    steps: list[tuple[int, int]] = []
    binswarm.prepare(lambda done, total: steps.append((done, total)))
    assert steps and steps[-1][0] == steps[-1][1] == len(steps)


def test_algorithms_differ_and_beat_random():
    covs = {}
    for alg in ("proposed", "random"):
        covs[alg] = np.mean([simulate(build_scenario(f"random:20x20:seed={100 + i}", robots=4, seed=i), alg)
                             .result.coverage[-1] for i in range(4)])
    assert covs["proposed"] > covs["random"] + 0.2
