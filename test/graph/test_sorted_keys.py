"""The sort-based key set operations agree with numpy's on random, repeated and empty keys."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.graph.sorted_keys import differences, unique_keys, unique_keys_inverse


@pytest.mark.parametrize("seed", range(20))
def test_key_operations_equal_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    size, high = int(rng.integers(0, 300)), int(rng.integers(1, 500))
    a, b = rng.integers(0, high, size), rng.integers(0, high, int(rng.integers(0, 300)))
    np.testing.assert_array_equal(unique_keys(a), np.unique(a))
    distinct, first, inverse = unique_keys_inverse(a)
    expected, expected_first, expected_inverse = np.unique(a, return_index=True, return_inverse=True)
    np.testing.assert_array_equal(distinct, expected)
    np.testing.assert_array_equal(first, expected_first)
    np.testing.assert_array_equal(inverse, expected_inverse.ravel())
    only_a, only_b = differences(a, b)
    np.testing.assert_array_equal(only_a, np.setdiff1d(a, b))
    np.testing.assert_array_equal(only_b, np.setdiff1d(b, a))


def test_inverse_of_two_dimensional_keys_is_flat() -> None:
    keys = np.array([[5, 3], [3, 9]])
    distinct, first, inverse = unique_keys_inverse(keys)
    assert distinct.tolist() == [3, 5, 9] and first.tolist() == [1, 0, 3] and inverse.tolist() == [1, 0, 0, 2]
    empty = np.array([], dtype=np.int64)
    assert [d.size for d in differences(empty, empty)] == [0, 0]
    assert [d.tolist() for d in differences(np.array([4, 2, 4]), empty)] == [[2, 4], []]
