"""Behaviour of the `arpso` baseline on small crafted beliefs (the generic planner contract --
legality, determinism, no collisions -- is checked by the shared contract suite)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.belief import Belief
from swarm.core.cooperation import Token
from swarm.core.geometry import DIRECTIONS
from swarm.planners import DecisionContext, PlannerConfig, make_planner, take_turn
from swarm.planners.arpso import (
    BESTS_KEY,
    ArpsoParams,
    ArpsoPlanner,
    avoidance_point,
    discretise,
    inertia,
    make_field,
    ratio,
    window_cells,
)
from world.scenario import build_scenario
from tests.swarm.planners.beliefs import belief
from swarm.sim import simulate

NO_ROBOTS = np.zeros((0, 2))




def turn(planner, b: Belief, positions: list[tuple[int, int]], robot: int, token: Token,
         memory: dict, step: int = 0, seed: int = 0):
    ctx = DecisionContext(robot, step, seed, np.array(positions), b, None, memory)
    return take_turn(planner, ctx, token)


def test_attraction_is_normalised_potential_of_unsearched_cells() -> None:
    field = make_field(Belief.empty((15, 15)), NO_ROBOTS, ArpsoParams())
    assert field.attraction(np.array([[7, 7]]))[0] == pytest.approx(1.0)
    corner = field.attraction(np.array([[0, 0]]))[0]
    assert 0.2 < corner < 0.5  # only a quarter of the disc lies on the map
    assert make_field(belief((15, 15)), NO_ROBOTS, ArpsoParams()).attraction(np.array([[7, 7]]))[0] == 0.0


def test_nearer_unsearched_cells_attract_more() -> None:
    b = belief((9, 15), [(slice(None), slice(10, 15))])
    field = make_field(b, NO_ROBOTS, ArpsoParams())
    a = field.attraction(np.array([[4, c] for c in range(6, 10)]))
    assert np.all(np.diff(a) > 0)


def test_unsearched_space_behind_a_known_wall_does_not_attract() -> None:
    walls = [(r, 7) for r in range(9)]
    b = belief((9, 15), [(slice(None), slice(8, 15))], walls)
    blind = make_field(b, NO_ROBOTS, ArpsoParams())
    assert blind.attraction(np.array([[4, 5]]))[0] == 0.0
    seeing = make_field(b, NO_ROBOTS, ArpsoParams(line_of_sight=False))
    assert seeing.attraction(np.array([[4, 5]]))[0] > 0.0


def test_other_robots_and_obstacles_repel() -> None:
    b = Belief.empty((15, 15))
    b.obstacle[7, 9] = True
    cells = np.array([[7, 3], [7, 8]])
    lone = make_field(b, NO_ROBOTS, ArpsoParams()).fitness(cells)
    assert lone[1] < lone[0]  # next to the obstacle
    crowded = make_field(b, np.array([[7.0, 4.0]]), ArpsoParams()).fitness(cells)
    assert crowded[0] < lone[0]


def test_avoidance_point_steps_away_from_obstacles() -> None:
    b = Belief.empty((9, 9))
    field = make_field(b, NO_ROBOTS, ArpsoParams())
    assert avoidance_point(field, window_cells(b, (4, 4))).tolist() == [4, 4]  # open: no pull
    b.obstacle[3:6, 5] = True
    field = make_field(b, NO_ROBOTS, ArpsoParams())
    assert avoidance_point(field, window_cells(b, (4, 4)))[1] == 3  # away from the wall


def test_moves_towards_unsearched_area() -> None:
    b = belief((15, 15), [(slice(None), slice(9, 15))])
    planner = ArpsoPlanner()
    for seed in range(10):
        d = turn(planner, b, [(7, 6)], 0, Token(0, [0]), {}, seed=seed)
        assert DIRECTIONS[d.heading][1] == 1, seed  # E, NE or SE


def test_keeps_momentum_when_nothing_pulls() -> None:
    b = belief((15, 15))
    memory = {"v": [0.0, 1.5], "pbest": [7, 7], "pbest_a": 0.0, "gbest": [7, 7]}
    d = turn(ArpsoPlanner(), b, [(7, 7)], 0, Token(0, [0]), memory)
    assert d.heading == 0  # still east


def test_global_best_travels_down_the_order() -> None:
    # robot 0 sits beside unsearched space; robot 1 is far away in a searched area. (A best is
    # judged with the repulsion of the robot standing by it, so keep that repulsion mild here.)
    b = belief((12, 20), [(slice(0, 12), slice(17, 20))])
    positions = [(6, 15), (6, 2)]
    planner = ArpsoPlanner(PlannerConfig(options={"arpso": {"k_rob": 0.1}}))
    token = Token(0, [0, 1])
    memories = [{}, {}]
    turn(planner, b, positions, 0, token, memories[0])
    turn(planner, b, positions, 1, token, memories[1])
    assert token.extra[BESTS_KEY][0] == memories[0]["pbest"]
    assert memories[1]["gbest"] == memories[0]["pbest"]
    assert memories[0]["pbest"][1] == 16


def test_personal_best_is_reevaluated_not_remembered_stale() -> None:
    b = belief((9, 9))
    memory = {"v": [0.0, 0.0], "pbest": [1, 1], "pbest_a": 0.9, "gbest": [1, 1]}
    b.searched[6:, 6:] = False  # the old best area is searched now; new unsearched space is SE
    turn(ArpsoPlanner(), b, [(4, 4)], 0, Token(0, [0]), memory)
    assert memory["pbest"] == [5, 5]
    assert memory["pbest_a"] < 0.9


def test_inertia_adapts_to_evolution_speed_and_aggregation() -> None:
    p = ArpsoParams(w_ini=1.0, alpha=0.5, beta=0.2, w_min=0.2, w_max=1.0)
    assert inertia(1.0, 0.0, p) == pytest.approx(1.0)
    assert inertia(0.0, 0.0, p) == pytest.approx(0.5)  # best changing fast: exploit
    assert inertia(0.0, 1.0, p) == pytest.approx(0.7)  # swarm aggregated: explore more
    assert inertia(0.0, 0.0, ArpsoParams(alpha=1.0)) == pytest.approx(ArpsoParams().w_min)
    assert ratio(0.0, 0.0) == 1.0 and ratio(1.0, 4.0) == 0.25


@settings(max_examples=50, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.lists(st.booleans(), min_size=8, max_size=8))
def test_discretised_heading_is_legal_and_closest(dr: float, dc: float, mask: list[bool]) -> None:
    legal = np.array(mask)
    v = np.array([dr, dc])
    if not legal.any() or np.hypot(dr, dc) < 1e-3:
        return
    d = discretise(v, legal, lambda: np.random.default_rng(0))
    assert legal[d]
    unit = DIRECTIONS / np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)
    cos = unit @ v / np.hypot(dr, dc)
    assert cos[d] >= cos[legal].max() - 1e-9


def test_memory_and_token_stay_serialisable() -> None:
    b = belief((12, 12), [(slice(0, 12), slice(8, 12))])
    positions = [(3, 3), (8, 3), (5, 6)]
    planner = ArpsoPlanner()
    memories = [{}, {}, {}]
    for step in range(3):
        token = Token(step, [2, 0, 1])
        for r in token.order:
            turn(planner, b, positions, r, token, memories[r], step=step)
        assert msgpack.unpackb(msgpack.packb(token.extra)) == token.extra
    for m in memories:
        assert msgpack.unpackb(msgpack.packb(m)) == m
        assert set(m) == {"v", "pbest", "pbest_a", "gbest"}
        assert all(isinstance(x, float) for x in m["v"])


def test_rejects_unknown_options() -> None:
    with pytest.raises(ValueError, match="omega"):  # at construction, not at the first decision
        make_planner("arpso", PlannerConfig(options={"arpso": {"omega": 1}}))


def test_beats_random_on_generated_maps() -> None:
    def cov(alg: str, i: int) -> float:
        return simulate(build_scenario(f"random:20x20:seed={i}", robots=4, seed=i), alg).result.coverage[-1]

    arpso = np.mean([cov("arpso", i) for i in range(3)])
    assert arpso > 0.75 > np.mean([cov("random", i) for i in range(3)])
