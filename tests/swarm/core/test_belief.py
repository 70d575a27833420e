import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.belief import Belief, Observation
from swarm.core.geometry import window_slices


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 9), st.integers(1, 9), st.integers(0, 40), st.integers(0, 2**32 - 1))
def test_applying_windows_at_once_is_applying_them_one_by_one(h, w, n, seed):
    """Observations on every kind of cell (corners, edges, shared cells, a one-cell-wide map) of a
    true map: the batched update gives the same searched cells and obstacles as Algorithm 2's loop."""
    rng = np.random.default_rng(seed)
    truth = rng.random((h, w)) < 0.3
    cells = np.stack([rng.integers(0, h, n), rng.integers(0, w, n)], 1)
    one, many = Belief.empty((h, w)), Belief.empty((h, w))
    windows = []
    for i, cell in enumerate(cells.tolist()):
        rs, cs = window_slices((h, w), cell)
        windows.append(truth[rs, cs])
        one.apply(Observation(i, 0, tuple(cell), truth[rs, cs]))
    flags = np.concatenate([x.ravel() for x in windows]) if windows else np.zeros(0, bool)
    many.apply_windows(cells.reshape(-1, 2), flags)
    assert np.array_equal(one.searched, many.searched) and np.array_equal(one.obstacle, many.obstacle)
    assert many.searched.sum() >= min(n, 1)  # something was applied when there was an observation


def test_a_window_with_the_wrong_number_of_flags_is_refused():
    belief = Belief.empty((4, 4))
    with pytest.raises(ValueError, match="4 obstacle flags for 9 window cells"):
        belief.apply_windows(np.array([[1, 1]]), np.zeros(4, bool))
    assert not belief.searched.any()
