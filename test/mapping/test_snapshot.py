"""Mapper snapshots without ROS: save to a bag, resume in a fresh mapper, refuse bad bags, reset."""

from __future__ import annotations

import numpy as np
import pytest
from test_mapper import CATEGORIES, floor_grid, tour

from topo_spn.data.bags import read_sequence_bag
from topo_spn.graph.topo_map import maps_close
from topo_spn.mapping import TopologicalMapper
from topo_spn.mapping.mapper import InputLimits
from topo_spn.mapping.snapshot import SnapshotError, load_snapshot, save_snapshot

HALF = 30  # poses of the tour mapped before saving


def _poses(xy: np.ndarray) -> np.ndarray:
    return np.column_stack([0.1 * np.arange(len(xy)), xy, np.zeros(len(xy))])


@pytest.fixture
def saved(tmp_path):
    """A mapper after the first part of the tour, and the bag it was saved to."""
    grid, xy = floor_grid(), tour()[:HALF]
    mapper = TopologicalMapper(CATEGORIES)
    for pose in xy:
        mapper.update(grid, pose)
    mapper.topo_map.set_category(mapper.current_place, "CR")
    return mapper, save_snapshot(tmp_path / "snapshot", mapper.topo_map, mapper.grid, _poses(xy))


def test_a_saved_map_resumes_in_a_fresh_mapper(saved) -> None:
    original, bag = saved
    assert maps_close(read_sequence_bag(bag).topo_map, original.topo_map), "the bag is a sequence bag"
    resumed = TopologicalMapper(CATEGORIES)
    snapshot = load_snapshot(resumed, bag, InputLimits())
    assert len(snapshot.poses) == HALF
    assert maps_close(resumed.topo_map, original.topo_map)
    assert resumed.topo_map.revision == original.topo_map.revision
    assert np.array_equal(resumed.grid.data, original.grid.data)
    assert resumed.current_place == original.current_place
    loaded_ids = set(resumed.topo_map.places)
    for pose in tour()[HALF:]:
        update = resumed.update(None, pose)
        assert all(p.id > max(loaded_ids) for p in update.added_places), "new ids continue after the loaded ones"
    final = resumed.topo_map
    visited = [i for i in loaded_ids if not original.topo_map.places[i].placeholder]
    assert all(i in final and not final.places[i].placeholder for i in visited), "visited places are kept"
    assert len(final.connected_components()) == 1
    assert final.places[original.current_place].category == "CR"


def test_an_existing_path_is_refused_and_left_untouched(saved) -> None:
    mapper, bag = saved
    before = {f: f.read_bytes() for f in bag.iterdir()}
    with pytest.raises(SnapshotError, match="exists already"):
        save_snapshot(bag, mapper.topo_map, mapper.grid, _poses(tour()[:1]))
    assert {f: f.read_bytes() for f in bag.iterdir()} == before
    with pytest.raises(SnapshotError, match="no occupancy grid"):
        save_snapshot(bag.parent / "empty", TopologicalMapper(CATEGORIES).topo_map, None, _poses(tour()[:0]))
    assert not (bag.parent / "empty").exists()


def test_a_corrupt_missing_or_foreign_bag_leaves_the_map_as_it_was(saved, tmp_path) -> None:
    mapper, bag = saved
    kept = mapper.topo_map.copy()
    with pytest.raises(SnapshotError, match="no such bag"):
        load_snapshot(mapper, tmp_path / "nope", InputLimits())
    with pytest.raises(SnapshotError, match="categories"):
        load_snapshot(TopologicalMapper(("A", "B")), bag, InputLimits())
    with pytest.raises(SnapshotError, match="grid refused"):
        load_snapshot(mapper, bag, InputLimits(max_cells=100))
    (data_file,) = bag.glob("*.mcap")
    data_file.write_bytes(data_file.read_bytes()[:300])
    with pytest.raises(SnapshotError, match="truncated"):
        load_snapshot(mapper, bag, InputLimits())
    assert maps_close(mapper.topo_map, kept) and mapper.topo_map.revision == kept.revision
    assert mapper.update(None, tour()[HALF]).skipped is None, "the mapper maps on"


def test_reset_starts_an_empty_map_of_a_higher_revision_on_the_same_grid(saved) -> None:
    mapper, _ = saved
    revision, largest = mapper.topo_map.revision, max(mapper.topo_map.places)
    mapper.reset()
    assert len(mapper.topo_map) == 0 and mapper.topo_map.revision == revision + 1
    assert mapper.current_place is None
    update = mapper.update(None, tour()[0])
    assert update.added_places and min(p.id for p in update.added_places) > largest
    assert update.revision > revision + 1
