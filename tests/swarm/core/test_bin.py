import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from swarm.core.bin import BinParams, equilibrium, external_input, integrate, integrate_patch, lateral_input, reach

P = BinParams()


def residual(Q: np.ndarray, rho: np.ndarray, p: BinParams) -> np.ndarray:
    """dQ/dt of eq. (4)."""
    excite = np.maximum(rho, 0) + lateral_input(Q, p)
    inhibit = np.maximum(-rho, 0)
    return -p.A * Q + (p.B - Q) * excite - (p.D + Q) * inhibit


shapes = st.tuples(st.integers(1, 9), st.integers(1, 9))


@st.composite
def states(draw):
    shape = draw(shapes)
    rho = draw(arrays(float, shape, elements=st.sampled_from([-P.C, 0.0, P.C])))
    Q = draw(arrays(float, shape, elements=st.floats(-P.D, P.B)))
    return Q, rho


@settings(max_examples=150, deadline=None)
@given(states(), st.floats(0.1, 50.0), st.integers(1, 10))
def test_exact_scheme_stays_in_bounds(state, time, substeps):
    Q, rho = state
    p = BinParams(time=time, substeps=substeps)
    for _ in range(5):
        Q = integrate(Q, rho, p)
        assert Q.min() >= -P.D - 1e-12 and Q.max() <= P.B + 1e-12


@settings(max_examples=40, deadline=None)
@given(states())
def test_settles_to_equilibrium_under_constant_input(state):
    _, rho = state
    Qe = equilibrium(rho, P)
    assert np.abs(residual(Qe, rho, P)).max() < 1e-9
    # Integrating further leaves it where it is.
    assert np.allclose(integrate(Qe, rho, P), Qe, atol=1e-9)


def test_isolated_neuron_equilibria_by_hand():
    # One cell, no neighbours: Q* = B C / (A + C) when unsearched, -D C / (A + C) for an obstacle.
    up = equilibrium(np.array([[P.C]]), P)
    down = equilibrium(np.array([[-P.C]]), P)
    assert np.isclose(up[0, 0], 0.4 * 2 / 2.2)
    assert np.isclose(down[0, 0], -0.5 * 2 / 2.2)
    assert equilibrium(np.array([[0.0]]), P)[0, 0] == 0.0


def test_external_input_meaning():
    searched = np.array([[False, True, True]])
    obstacle = np.array([[True, False, True]])
    # Unsearched -> +C even if it hides an obstacle; searched free -> 0; searched obstacle -> -C.
    assert external_input(searched, obstacle, 2.0).tolist() == [[2.0, 0.0, -2.0]]


def test_lateral_weights_edge_and_diagonal():
    Q = np.zeros((3, 3))
    Q[0, 1] = 1.0  # edge neighbour of the centre
    Q[0, 0] = 1.0  # diagonal neighbour
    Q[2, 2] = -1.0  # negative activity never excites
    lat = lateral_input(Q, P)
    assert np.isclose(lat[1, 1], 0.1 + 0.1 / np.sqrt(2))


def test_euler_scheme_is_available_and_differs():
    rho = np.full((4, 4), P.C)
    Q0 = np.zeros((4, 4))
    exact = integrate(Q0, rho, BinParams(time=1.0, substeps=100))
    euler = integrate(Q0, rho, BinParams(time=1.0, substeps=100, scheme="euler"))
    # Both converge to the same trajectory as the sub-step shrinks (Euler is first order).
    assert np.allclose(exact, euler, atol=2e-3) and not np.array_equal(exact, euler)
    # With dt = 1 Euler overshoots the upper bound (C = 2 against A = 0.2): why exact is the default.
    assert integrate(Q0, rho, BinParams(time=1.0, substeps=1, scheme="euler")).max() > P.B


def test_activity_spreads_from_unsearched_cells():
    # A searched corridor with unsearched cells at one end: activity along it decays with distance.
    rho = np.zeros((1, 8))
    rho[0, 0] = P.C
    Q = equilibrium(rho, P)
    assert np.all(np.diff(Q[0]) < 0) and Q[0, -1] > 0


@st.composite
def patches(draw):
    """A random belief-like grid and a patch of it, with random integration settings."""
    h, w = draw(st.integers(1, 30)), draw(st.integers(1, 30))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    Q = rng.uniform(-P.D, P.B, (h, w))
    rho = rng.choice([-P.C, 0.0, P.C], (h, w))
    r0, c0 = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
    r1, c1 = draw(st.integers(r0 + 1, h)), draw(st.integers(c0 + 1, w))
    params = BinParams(time=draw(st.sampled_from([0.0, 1.0, 5.0, 20.0, 37.5])), substeps=draw(st.integers(1, 6)),
                       scheme=draw(st.sampled_from(["exact", "euler"])))
    return Q, rho, slice(r0, r1), slice(c0, c1), params


@settings(max_examples=300, deadline=None)
@given(patches())
def test_integrate_patch_equals_the_full_integration_inside_and_keeps_the_rest(case):
    Q, rho, rows, cols, params = case
    full = integrate(Q, rho, params)
    local = Q.copy()
    integrate_patch(local, lambda rs, cs: rho[rs, cs], params, rows, cols)
    inside = np.zeros(Q.shape, bool)
    inside[rows, cols] = True
    assert np.allclose(local[inside], full[inside], rtol=0, atol=1e-12)
    assert np.array_equal(local[~inside], Q[~inside])


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 6), st.floats(2.0, 10.0), st.integers(0, 2**32 - 1))
def test_a_change_travels_exactly_reach_cells_in_one_integration(substeps, sub_time, seed):
    """The halo of integrate_patch is exactly wide enough: with positive activity everywhere (so
    every cell passes its change on), a change of one cell's Q reaches ``reach`` cells and no
    further (sub-steps of at least 2 units, so that what arrives is not lost to rounding)."""
    params = BinParams(time=substeps * sub_time, substeps=substeps)
    m = reach(params)
    n = 2 * m + 5
    rng = np.random.default_rng(seed)
    Q = rng.uniform(0.05, P.B, (n, n))
    rho = np.zeros((n, n))  # searched free: the activity is the neighbours' alone, the most sensitive to them
    bumped = Q.copy()
    bumped[n // 2, n // 2] -= 0.04
    diff = np.abs(integrate(bumped, rho, params) - integrate(Q, rho, params))
    rr, cc = np.indices(diff.shape)
    dist = np.maximum(abs(rr - n // 2), abs(cc - n // 2))
    assert not diff[dist > m].any()
    assert diff[dist == m].max() > 0
