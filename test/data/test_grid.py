"""The one occupancy-grid converter: raw values for bags, the threshold rule for the mapper."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.data import msg_types as mt
from topo_spn.data.grid import FREE, OCCUPIED, OCCUPIED_THRESHOLD, UNKNOWN, GridError, grid_from_row_major

RAW = [0, 1, OCCUPIED_THRESHOLD - 1, -1, OCCUPIED_THRESHOLD, 100]


def test_raw_values_are_kept_and_thresholded_ones_folded_by_the_one_rule() -> None:
    raw = grid_from_row_major(RAW, 3, 2, 0.05, -1.0, 2.0, thresholded=False)
    assert raw.data.tolist() == [RAW[:3], RAW[3:]]
    assert (raw.origin_x, raw.origin_y, raw.resolution) == (-1.0, 2.0, 0.05)
    folded = grid_from_row_major(RAW, 3, 2, 0.05, thresholded=True)
    assert folded.data.tolist() == [[FREE, FREE, FREE], [UNKNOWN, OCCUPIED, OCCUPIED]]


def test_the_converter_refuses_what_nav_msgs_cannot_mean() -> None:
    with pytest.raises(GridError, match="no cells"):
        grid_from_row_major([], 0, 3, 0.05, thresholded=False)
    with pytest.raises(GridError, match="6 values for 4 x 2"):
        grid_from_row_major(RAW, 4, 2, 0.05, thresholded=False)
    with pytest.raises(GridError, match="-1"):
        grid_from_row_major([0, 101, 0, 0, 0, 0], 3, 2, 0.05, thresholded=True)
    assert grid_from_row_major([0, 101, 0, 0, 0, 0], 3, 2, 0.05, thresholded=False).data[0, 1] == 101


def test_a_message_reads_back_its_raw_values_without_sharing_its_buffer() -> None:
    typestore = mt.open_typestore()
    grid = grid_from_row_major(RAW, 3, 2, 0.05, 0.5, -0.5, thresholded=False)
    msg = mt.grid_to_msg(typestore, grid)
    back = mt.grid_from_msg(msg)
    assert back.data.tolist() == grid.data.tolist()
    assert (back.origin_x, back.origin_y, back.resolution) == (0.5, -0.5, pytest.approx(0.05))
    msg.data[:] = 7
    assert not np.any(back.data == 7)
