import numpy as np

from swarm.core.belief import Belief
from swarm.core.bin import external_input, integrate
from swarm.core.cooperation import Token, decision_order, legal_moves, record_decision, start_vbin, update_vbin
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
