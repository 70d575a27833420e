import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.belief import Belief
from swarm.core.bin import BinParams, external_input, integrate, reach
from swarm.core.cooperation import Token, decision_order, legal_moves, record_decision, start_vbin, update_vbin
from swarm.core.geometry import DIRECTIONS
from swarm.core.rng import Purpose, rng_for


def test_order_first_random_then_nearest_neighbour():
    positions = np.array([[0, 0], [0, 5], [0, 1], [4, 4], [0, 3]])
    for step in range(6):
        first = int(rng_for(7, step, -1, Purpose.ORDER).integers(5))
        order = decision_order(positions, 7, step)
        assert order[0] == first and sorted(order) == [0, 1, 2, 3, 4]
    # Hand-computed: from robot 0 at (0,0): 2 (dist 1), then 4 (2), then 1 (2; 3 is sqrt(17)), then 3.
    step = next(k for k in range(50) if int(rng_for(7, k, -1, Purpose.ORDER).integers(5)) == 0)
    assert decision_order(positions, 7, step) == [0, 2, 4, 1, 3]


def test_order_ties_go_to_the_lower_id():
    positions = np.array([[2, 2], [2, 3], [2, 1], [3, 2]])  # 1, 2 and 3 all at distance 1 from 0
    step = next(k for k in range(50) if int(rng_for(0, k, -1, Purpose.ORDER).integers(4)) == 0)
    assert decision_order(positions, 0, step)[:2] == [0, 1]


def test_order_skips_dead_robots():
    positions = np.array([[0, 0], [0, 1], [0, 2]])
    order = decision_order(positions, 1, 0, alive=np.array([True, False, True]))
    assert sorted(order) == [0, 2]


def literal_order(positions: np.ndarray, seed: int, step: int, alive: np.ndarray) -> list[int]:
    """Algorithm 4 as written: from the seeded first robot, the nearest unordered one (lower id on ties)."""
    ids = [i for i in range(len(positions)) if alive[i]]
    pos = positions.tolist()
    order = [ids[int(rng_for(seed, step, -1, Purpose.ORDER).integers(len(ids)))]] if ids else []
    rest = [i for i in ids if i not in order]
    while rest:
        r0, c0 = pos[order[-1]]
        nxt = min(rest, key=lambda i: ((pos[i][0] - r0) ** 2 + (pos[i][1] - c0) ** 2, i))
        order.append(nxt)
        rest.remove(nxt)
    return order


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 150), st.sampled_from([3, 12, 60, 200]), st.integers(0, 2**32 - 1))
def test_the_order_is_algorithm_4s_on_crowded_and_sparse_swarms(n, side, seed):
    """Past NEAREST robots the order walks partial neighbour lists: on swarms packed into a few
    cells (shared cells, many ties) and spread over a large map, with robots left out, it is still
    the literal nearest-neighbour chain."""
    rng = np.random.default_rng(seed)
    positions = rng.integers(0, side, (n, 2))
    alive = rng.random(n) > 0.2
    assert decision_order(positions, seed % 997, 5, alive) == literal_order(positions, seed % 997, 5, alive)


def test_vbin_update_marks_the_predicted_windows():
    belief = Belief.empty((8, 8))
    belief.searched[:2, :] = True
    belief.update_bin()
    token = Token(0, [0])
    start_vbin(token, belief)
    before = token.vbin_Q.copy()
    path = ((3, 3), (3, 4), (4, 5))
    update_vbin(token, belief, path)
    expected = belief.searched.copy()
    for r, c in path:
        expected[r - 1:r + 2, c - 1:c + 2] = True
    assert np.array_equal(token.vbin_searched, expected)
    rho = external_input(expected, belief.obstacle, belief.params.C)
    assert np.array_equal(token.vbin_Q, integrate(before, rho, belief.params))
    # The real belief is untouched: the VBIN is virtual.
    assert not belief.searched[3, 3]
    # Activity in the swept windows falls relative to the unswept copy.
    assert token.vbin_Q[3, 4] < integrate(before, belief.rho(), belief.params)[3, 4]


def test_legal_moves_respect_obstacles_decisions_and_waiting_robots():
    obstacle = np.zeros((3, 3), bool)
    obstacle[0, 2] = True  # north-east of the centre
    positions = np.array([[1, 1], [1, 2], [2, 2]])
    token = Token(0, [1, 0, 2])
    record_decision(token, 1, (0, 1), ((0, 1),))  # robot 1 moves north-west of itself, above robot 0
    legal = legal_moves(obstacle, positions, 0, token)
    # heading 0 east (1,2): robot 1 has left it -> legal; 1 NE obstacle; 2 N (0,1) taken by robot 1;
    # 7 SE (2,2): robot 2 has not decided yet -> blocked.
    assert legal[0] and not legal[1] and not legal[2] and not legal[7]
    assert legal[3] and legal[4] and legal[5] and legal[6]


def _random_belief(rng, h, w):
    belief = Belief.empty((h, w))
    belief.searched[:] = rng.random((h, w)) < rng.uniform(0, 0.8)
    belief.obstacle[:] = belief.searched & (rng.random((h, w)) < 0.2)
    belief.Q[:] = rng.uniform(-belief.params.D, belief.params.B, (h, w))
    return belief


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(1, 4), st.integers(1, 5), st.integers(0, 2**32 - 1))
def test_local_vbin_equals_the_literal_one_within_its_radius(h, w, horizon, substeps, seed):
    """The ``local`` VBIN update: the same swept mask, the literal update's values (to 1e-12)
    within L + 1 + substeps of the robot, and the input's values elsewhere."""
    rng = np.random.default_rng(seed)
    belief = _random_belief(rng, h, w)
    belief.params = BinParams(time=float(rng.uniform(1, 30)), substeps=substeps,
                              scheme=str(rng.choice(["exact", "euler"])))
    cell = (int(rng.integers(h)), int(rng.integers(w)))
    path, here = [], cell
    for _ in range(horizon):  # L predicted moves, off the map allowed as the DMPC predicts them
        here = (here[0] + int(rng.integers(-1, 2)), here[1] + int(rng.integers(-1, 2)))
        path.append(here)
    path = tuple((r, c) for r, c in path if 0 <= r < h and 0 <= c < w)
    radius = horizon + 1 + reach(belief.params)
    literal, local = Token(0, [0]), Token(0, [0])
    start_vbin(literal, belief)
    start_vbin(local, belief)
    before = local.vbin_Q.copy()
    update_vbin(literal, belief, path)
    update_vbin(local, belief, path, cell, radius)
    assert np.array_equal(local.vbin_searched, literal.vbin_searched)
    rr, cc = np.indices((h, w))
    inside = np.maximum(abs(rr - cell[0]), abs(cc - cell[1])) <= radius
    assert np.allclose(local.vbin_Q[inside], literal.vbin_Q[inside], rtol=0, atol=1e-12)
    assert np.array_equal(local.vbin_Q[~inside], before[~inside])
    # within the radius sits everything this decision's sweep changed
    unswept = Token(0, [0])
    start_vbin(unswept, belief)
    update_vbin(unswept, belief, ())
    assert np.array_equal(unswept.vbin_Q[~inside], literal.vbin_Q[~inside])


def _brute_legal(obstacle, positions, robot, token):
    h, w = obstacle.shape
    blocked = set(token.decided.values())
    blocked |= {tuple(map(int, positions[o])) for o in range(len(positions)) if o != robot and o not in token.decided}
    r0, c0 = map(int, positions[robot])
    return np.array([0 <= r0 + dr < h and 0 <= c0 + dc < w and not obstacle[r0 + dr, c0 + dc]
                     and (r0 + dr, c0 + dc) not in blocked for dr, dc in DIRECTIONS])


@settings(max_examples=100, deadline=None)
@given(st.integers(2, 30), st.integers(0, 2**32 - 1))
def test_the_token_lookups_agree_with_a_pass_over_every_robot(n, seed):
    """Legal moves, O(R_m) and the order, with the token's running lookups, against brute force."""
    rng = np.random.default_rng(seed)
    h, w = 9, 8
    cells = rng.choice(h * w, n, replace=False) if n <= h * w else np.arange(h * w)
    positions = np.stack([cells // w, cells % w], 1)
    obstacle = rng.random((h, w)) < 0.15
    obstacle[positions[:, 0], positions[:, 1]] = False
    order = decision_order(positions, seed % 1000, 3)
    pos = positions.tolist()
    expected = [order[0]]
    rest = [i for i in range(n) if i != order[0]]
    while rest:
        r0, c0 = pos[expected[-1]]
        nxt = min(rest, key=lambda i: (pos[i][0] - r0) ** 2 + (pos[i][1] - c0) ** 2)
        expected.append(nxt)
        rest.remove(nxt)
    assert order == expected
    token = Token(3, order)
    for k, robot in enumerate(order):
        if k == 2:
            token.decided[order[0]] = token.decided[order[0]]  # a direct write: still consistent
        legal = legal_moves(obstacle, positions, robot, token)
        assert np.array_equal(legal, _brute_legal(obstacle, positions, robot, token))
        reserved = np.zeros((h, w), bool)
        for r, c in token.planned:
            if 0 <= r < h and 0 <= c < w:
                reserved[r, c] = True
        assert np.array_equal(token.reserved_mask((h, w)), reserved)
        ok = np.flatnonzero(legal)
        here = tuple(pos[robot])
        nxt = here if ok.size == 0 else (here[0] + int(DIRECTIONS[ok[0]][0]), here[1] + int(DIRECTIONS[ok[0]][1]))
        record_decision(token, robot, nxt, (nxt, (nxt[0] + 1, nxt[1]), (nxt[0] - 1, nxt[1] + 9)))
    if len(order) > 1:  # deciding again replaces the robot's claim
        record_decision(token, order[0], tuple(pos[order[0]]), ())
        assert token.taken() == Token(3, order, dict(token.decided)).taken()
