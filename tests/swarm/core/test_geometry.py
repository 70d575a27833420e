"""The motion model's grid helpers: the 3x3 dilation every coverage mask is built from."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from swarm.core.geometry import dilate, window_slices


def windows_touching(mask: np.ndarray) -> np.ndarray:
    """The definition, cell by cell: a cell is in when a cell of ``mask`` senses it."""
    out = np.zeros(mask.shape, bool)
    for r, c in zip(*np.nonzero(mask)):
        out[window_slices(mask.shape, (r, c))] = True
    return out


@settings(max_examples=200, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 9), st.integers(1, 9))))
def test_dilate_is_the_union_of_the_sensed_windows(mask: np.ndarray) -> None:
    assert np.array_equal(dilate(mask), windows_touching(mask))


def test_dilate_does_not_wrap_and_keeps_its_input() -> None:
    mask = np.zeros((4, 5), bool)
    mask[0, 4] = True
    before = mask.copy()
    out = dilate(mask)
    assert np.array_equal(mask, before)
    assert np.array_equal(np.argwhere(out), [[0, 3], [0, 4], [1, 3], [1, 4]])


def test_dilate_carries_trailing_axes() -> None:
    mask = np.zeros((3, 3, 2), bool)
    mask[1, 1, 0] = True
    out = dilate(mask)
    assert out[..., 0].all() and not out[..., 1].any()
