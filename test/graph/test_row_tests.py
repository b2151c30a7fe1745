"""The per-row any / all helpers agree with numpy's reductions, empty and PAD cases included."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.graph.row_tests import all_per_row, any_marked, any_per_row


@pytest.mark.parametrize("width", [0, 1, 2, 3, 6])
def test_any_and_all_per_row_match_numpy(width: int) -> None:
    rng = np.random.default_rng(width)
    mask = rng.random((500, width)) < 0.3
    assert np.array_equal(any_per_row(mask), mask.any(axis=1))
    assert np.array_equal(all_per_row(mask), mask.all(axis=1))


def test_rows_are_the_last_axis_whatever_the_leading_ones() -> None:
    mask = np.random.default_rng(2).random((3, 40, 5)) < 0.6  # [batch, places, categories]
    assert np.array_equal(any_per_row(mask), mask.any(axis=-1))
    assert np.array_equal(all_per_row(mask), mask.all(axis=-1))
    assert all_per_row(np.zeros((2, 3, 0), dtype=bool)).shape == (2, 3)


def test_any_per_row_leaves_its_input_alone() -> None:
    mask = np.array([[True, False], [False, False]])
    result = any_per_row(mask)
    result[:] = False
    assert mask.tolist() == [[True, False], [False, False]]


def test_any_marked_reads_the_marks_through_the_index() -> None:
    marks = np.array([False, True, False, False])  # entry 3: where the caller sends empty slots
    index = np.array([[0, 2], [0, 1], [3, 3], [1, 3]])
    assert any_marked(marks, index).tolist() == [False, True, False, True]
    rng = np.random.default_rng(1)
    marks = rng.random(100) < 0.1
    index = rng.integers(0, 100, (300, 3))
    assert np.array_equal(any_marked(marks, index), marks[index].any(axis=1))
