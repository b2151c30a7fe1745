"""The pose-thinning rule shared by the live node, the offline mapper and the quality measures."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.mapping import MapperConfig
from topo_spn.mapping.thinning import far_enough, thin_path


def test_a_pose_is_mapped_that_far_in_a_straight_line_from_the_last_mapped_one() -> None:
    assert far_enough(None, (5.0, 5.0), 0.5)  # the first pose always
    assert far_enough((0.0, 0.0), (0.3, 0.4), 0.5) and not far_enough((0.0, 0.0), (0.3, 0.39), 0.5)
    assert far_enough((1.0, 1.0), (1.0, 1.0), 0.0)


def test_a_pose_is_kept_that_far_in_a_straight_line_from_the_last_kept() -> None:
    # there and back: 0.6 m of travel but never 0.5 m from the start, then 0.5 m out
    path = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 0.0], [0.5, 0.0], [0.6, 0.0], [0.7, 0.0]])
    assert thin_path(path, 0.5).tolist() == [[0.0, 0.0], [0.5, 0.0], [0.7, 0.0]]  # the last always
    assert thin_path(path, 0.0).tolist() == path.tolist()
    assert thin_path(np.zeros((0, 2)), 0.5).shape == (0, 2)


def test_the_distance_is_a_validated_mapper_parameter() -> None:
    assert MapperConfig().min_update_distance == 0.5
    with pytest.raises(ValueError, match="min_update_distance"):
        MapperConfig(min_update_distance=-0.1)
