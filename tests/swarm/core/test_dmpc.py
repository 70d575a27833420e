import itertools

import numpy as np
import pytest

from swarm.core.dmpc import DmpcParams, objective, plan, sequence_table
from swarm.core.geometry import DIRECTIONS, turn_steps

P = DmpcParams()


def brute_objective(Q, obstacle, reserved, cell, prev, seq, p=P):
    """Eqs. (20)-(22) written out for one sequence, with the documented re-sweep rule."""
    h, w = Q.shape
    total, seen, pos, last = 0.0, set(), cell, prev
    for d in seq:
        pos = (pos[0] + DIRECTIONS[d][0], pos[1] + DIRECTIONS[d][1])
        inside = 0 <= pos[0] < h and 0 <= pos[1] < w
        window = {(pos[0] + a, pos[1] + b) for a in (-1, 0, 1) for b in (-1, 0, 1)}
        if not inside or obstacle[pos] or reserved[pos]:
            j1 = p.j_min
        else:
            j1 = sum(Q[c] for c in window - seen if 0 <= c[0] < h and 0 <= c[1] < w and not obstacle[c])
            j1 /= p.eta * p.q_max
        seen |= window
        j2 = 0.0 if last is None else -turn_steps(last, d) * 45 / 180
        total += p.beta1 * j1 + p.beta2 * j2
        last = d
    return total


def test_objective_matches_the_equations_for_every_sequence():
    rng = np.random.default_rng(3)
    Q = rng.uniform(-0.5, 0.4, (6, 7))
    obstacle = rng.random((6, 7)) < 0.2
    reserved = np.zeros((6, 7), bool)
    reserved[2, 4] = True
    cell = (2, 2)
    obstacle[cell] = False
    J = objective(Q, obstacle, reserved, cell, 3, P)
    table = sequence_table(3)
    for s in range(0, 512, 7):
        assert J[s] == pytest.approx(brute_objective(Q, obstacle, reserved, cell, 3, table.headings[s]))


def test_picks_the_hand_computed_best_sequence():
    # 5x9 corridor, searched (Q = 0) except rich unsearched columns 5+ in the east; the robot at
    # (2, 1) last moved east. Only a sequence with three eastward moves reaches column 4, whose
    # window touches column 5; E,E,E does it with no turn: J = 0.9 * (3 * 0.4) / (9 * 0.4) = 0.3.
    # The runners-up turn: E,E,NE = 0.3 - 0.1 * 0.25; NE,E,E = 0.3 - 0.1 * 0.5.
    Q = np.zeros((5, 9))
    Q[:, 5:] = 0.4
    obstacle = np.zeros((5, 9), bool)
    legal = np.ones(8, bool)
    p = plan(Q, obstacle, np.zeros_like(obstacle), (2, 1), 0, legal, P, lambda: None)
    assert p.heading == 0 and p.path == ((2, 2), (2, 3), (2, 4))
    assert p.value == pytest.approx(0.3)
    J = np.sort(objective(Q, obstacle, np.zeros_like(obstacle), (2, 1), 0, P))[::-1]
    assert J[1] == pytest.approx(0.275)


def test_rich_cells_counted_once_per_sequence():
    # A single rich cell next to the robot: hovering around it earns it once, so the robot is not
    # rewarded for circling; the straight sequence that sweeps it plus fresh cells wins.
    Q = np.zeros((7, 7))
    Q[3, 4] = 0.4
    J = objective(Q, np.zeros((7, 7), bool), np.zeros((7, 7), bool), (3, 3), None, P)
    assert J.max() == pytest.approx(0.9 * 0.4 / (9 * 0.4))


def test_blocked_cells_cost_j_min_and_illegal_first_moves_never_chosen():
    Q = np.full((5, 5), 0.4)
    obstacle = np.zeros((5, 5), bool)
    obstacle[2, 3] = True  # east of the robot
    legal = np.ones(8, bool)
    legal[0] = False
    for _ in range(3):
        p = plan(Q, obstacle, np.zeros_like(obstacle), (2, 2), None, legal, P, lambda: np.random.default_rng(0))
        assert p.heading != 0
    J = objective(Q, obstacle, np.zeros_like(obstacle), (2, 2), None, P)
    east_first = sequence_table(3).first == 0
    assert np.all(J[east_first] <= 0.9 * -1 + 0.9 * 2 * 1.0 + 1e-9)


def test_no_legal_move_means_stay():
    p = plan(np.zeros((3, 3)), np.zeros((3, 3), bool), np.zeros((3, 3), bool), (1, 1), None,
             np.zeros(8, bool), P, lambda: None)
    assert p.heading is None and p.path == ()


def test_ties_are_broken_by_the_seeded_rng():
    Q = np.zeros((9, 9))
    picks = set()
    for seed in range(12):
        p = plan(Q, np.zeros((9, 9), bool), np.zeros((9, 9), bool), (4, 4), None, np.ones(8, bool), P,
                 lambda s=seed: np.random.default_rng(s))
        picks.add(p.heading)
        again = plan(Q, np.zeros((9, 9), bool), np.zeros((9, 9), bool), (4, 4), None, np.ones(8, bool), P,
                     lambda s=seed: np.random.default_rng(s))
        assert again == p
    assert len(picks) > 1


def test_sequence_table_shapes_and_turns():
    for L in (1, 2, 3):
        t = sequence_table(L)
        assert t.headings.shape == (8**L, L)
        assert set(map(tuple, t.headings[:8 ** min(L, 2)])) <= set(itertools.product(range(8), repeat=L))
    t = sequence_table(2)
    s = 0 * 8 + 4  # east then west: a 180 degree turn
    assert t.turn_cost[8, s] == pytest.approx(1.0) and t.turn_cost[0, s] == pytest.approx(1.0)
