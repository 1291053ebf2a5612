"""Argument validation and cache safety."""

import numpy as np
import pytest

import icosphere as ico


@pytest.mark.parametrize("bad", [-1, 11])
def test_level_out_of_range(bad):
    with pytest.raises(ValueError, match="r must be in 0..10"):
        ico.icosphere(bad)


@pytest.mark.parametrize("bad", [2.0, "3", None, True])
def test_level_wrong_type(bad):
    with pytest.raises(TypeError, match="r must be an int"):
        ico.atlas_shape(bad)


def test_numpy_integer_level_is_accepted():
    assert ico.atlas_shape(np.int64(2)) == (5, 4, 8)


def test_coarsen_index_needs_level_one():
    with pytest.raises(ValueError, match="r >= 1"):
        ico.coarsen_index(0)


def test_cached_arrays_are_read_only():
    V, F = ico.icosphere(2)
    with pytest.raises(ValueError):
        V[0, 0] = 5.0
    with pytest.raises(ValueError):
        ico.padded_index(2)[0][0, 0, 0] = 3
