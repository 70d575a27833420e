import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.belief import Belief, Observation
from swarm.core.chains import Reach, part_of, schedule, single_chain, token_from_parts
from swarm.core.cooperation import Token, decision_order
from swarm.core.geometry import window_slices
from swarm.planners import DecisionContext, PlannerConfig, make_planner, take_turn


def _positions(seed: int, n: int, size: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cells = rng.choice(size * size, n, replace=False)
    return np.stack([cells // size, cells % size], 1).astype(np.int64)


def _chebyshev(a, b) -> int:
    return int(max(abs(int(a[0]) - int(b[0])), abs(int(a[1]) - int(b[1]))))


def test_reach_separation_adds_write_and_read():
    assert Reach(8, 12).separation == 20


def test_single_chain_is_the_order_with_one_parent_each():
    s = single_chain([3, 0, 2, 1])
    assert s.order == [3, 0, 2, 1] and s.hops == 4
    assert {r: s.parents[r] for r in s.order} == {3: [], 0: [3], 2: [0], 1: [2]} and s.children[1] == []
    assert s.children[3] == [0]


def test_no_separation_is_algorithm_4():
    pos = _positions(1, 9, 30)
    assert schedule(pos, 5, 3).order == decision_order(pos, 5, 3)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 40), st.integers(10, 60), st.integers(0, 12))
def test_schedule_waves_are_separated_and_parents_are_the_near_earlier_robots(seed, n, size, sep):
    n = min(n, size * size)
    pos = _positions(seed, n, size)
    alive = np.random.default_rng(seed + 1).random(n) < 0.9
    s = schedule(pos, seed, seed % 7, alive, sep)
    assert sorted(s.order) == sorted(decision_order(pos, seed, seed % 7, alive))
    place = {r: i for i, r in enumerate(s.order)}
    depth: dict[int, int] = {}
    for r in s.order:
        near_before = [q for q in s.order[:place[r]] if _chebyshev(pos[q], pos[r]) <= sep]
        assert s.parents[r] == near_before  # every robot it may be influenced by, in schedule order
        depth[r] = 1 + max((depth[p] for p in s.parents[r]), default=0)
        for p in s.parents[r]:
            assert r in s.children[p]
    assert s.hops == max(depth.values(), default=0) <= max(len(s.order), 1)
    # robots close enough to interact are never in the same wave: the chain never runs two at once
    # that could see each other; and with everyone within reach it is the single chain
    if all(_chebyshev(pos[a], pos[b]) <= sep for a in s.order for b in s.order):
        assert s.order == decision_order(pos, seed, seed % 7, alive) and s.hops == len(s.order)


def _belief(size: int, seed: int) -> Belief:
    """A belief with a few dozen sensed windows: an uneven BIN to plan on."""
    rng = np.random.default_rng(seed)
    b = Belief.empty((size, size))
    for i in range(40):
        cell = (int(rng.integers(size)), int(rng.integers(size)))
        rs, cs = window_slices((size, size), cell)
        window = rng.random((rs.stop - rs.start, cs.stop - cs.start)) < 0.2
        b.apply(Observation(i, 0, cell, window))
    for _ in range(3):
        b.update_bin()
    return b


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["proposed", "bin", "dmpc", "random"]), st.integers(2, 24))
def test_parts_from_the_parents_give_each_robot_the_single_chains_input(seed, algorithm, n):
    """The claim of swarm.core.chains: each robot, planning on its own BIN with only its parents'
    parts, decides and writes what the single chain in schedule order makes it decide and write."""
    size = 36
    planner = make_planner(algorithm, PlannerConfig(chains="local"))
    belief = _belief(size, seed)
    pos = _positions(seed, n, size)
    s = schedule(pos, seed, 4, None, planner.separation())
    radius = planner.token_reach().patch
    assert (radius is not None) == (algorithm == "proposed")
    # the single chain down the schedule's order, one token
    token = Token(4, s.order)
    seq_parts, seq_decisions = {}, {}
    for r in s.order:
        ctx = DecisionContext(r, 4, seed, pos, belief.copy(), None, {})
        seq_decisions[r] = take_turn(planner, ctx, token)
        seq_parts[r] = part_of(token, r, ctx.cell, radius)
    # each robot alone, with its parents' parts
    for r in s.order:
        mine = belief.copy()
        t = token_from_parts(4, s.order, mine, [seq_parts[p] for p in s.parents[r]], algorithm == "proposed")
        ctx = DecisionContext(r, 4, seed, pos, mine, None, {})
        d = take_turn(planner, ctx, t)
        assert d == seq_decisions[r]
        got = part_of(t, r, ctx.cell, radius)
        want = seq_parts[r]
        assert (got.robot, got.cell, got.path, got.rows, got.cols) == (want.robot, want.cell, want.path, want.rows,
                                                                       want.cols)
        if want.q is not None:
            assert np.array_equal(got.q, want.q) and np.array_equal(got.swept, want.swept)
