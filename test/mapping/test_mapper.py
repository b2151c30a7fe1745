"""The incremental mapper on a hand-made floor: visits, diffs, grid changes, evidence, bad input."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from topo_spn.data.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from topo_spn.graph.topo_map import TopoMap, maps_close
from topo_spn.mapping import GridPatch, MapperConfig, MapperInputError, MapUpdate, TopologicalMapper, grid_from_flat
from topo_spn.mapping.map_quality import edges_crossing_occupied, median_nearest_neighbour
from topo_spn.mapping.mapper import InputLimits, planar_rotation_problem

CATEGORIES = ("DW", "CR", "1PO", "2PO")
RES = 0.05


def floor_grid() -> OccupancyGrid:
    """A 12 m corridor (y in [0, 2]) with two 4 m x 3.9 m offices above it, 0.9 m doors at
    x = 2.5..3.4 and 7.5..8.4; 0.1 m walls, unknown outside. Origin (-1, -1)."""
    w, h = int(14 / RES), int(8 / RES)
    data = np.full((h, w), UNKNOWN, dtype=np.int8)

    def cells(x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
        return slice(int(round((y0 + 1) / RES)), int(round((y1 + 1) / RES))), slice(
            int(round((x0 + 1) / RES)), int(round((x1 + 1) / RES))
        )

    data[cells(-0.1, 12.1, -0.1, 6.1)] = OCCUPIED
    data[cells(0, 12, 0, 2)] = FREE
    data[cells(1, 5, 2.1, 6)] = FREE
    data[cells(6, 10, 2.1, 6)] = FREE
    data[cells(2.5, 3.4, 2, 2.1)] = FREE
    data[cells(7.5, 8.4, 2, 2.1)] = FREE
    return OccupancyGrid(data, RES, -1.0, -1.0)


def tour() -> np.ndarray:
    """Along the corridor centre line, into office 1 and back out, every 0.25 m."""
    legs = [(0.5, 1.0), (6.0, 1.0), (2.95, 1.0), (2.95, 4.0), (2.95, 1.0), (11.5, 1.0)]
    points = [np.array(legs[0])]
    for a, b in zip(legs[:-1], legs[1:]):
        a, b = np.array(a), np.array(b)
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / 0.25)))
        points.extend(a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:])
    return np.array(points)


Run = tuple[TopologicalMapper, list[MapUpdate]]


def run(config: MapperConfig | None = None, poses: np.ndarray | None = None) -> Run:
    grid = floor_grid()
    mapper = TopologicalMapper(CATEGORIES, config)
    updates = [mapper.update(grid, p) for p in (tour() if poses is None else poses)]
    return mapper, updates


@pytest.fixture(scope="module")
def mapped() -> Run:
    return run()


def _snapshot(topo_map: TopoMap) -> tuple:
    places = sorted((p.id, round(p.x, 9), round(p.y, 9), p.placeholder) for p in topo_map.places.values())
    edges = sorted((a, b, round(c, 9)) for a, b, c in topo_map.edges())
    return places, edges


def test_tour_maps_the_floor(mapped: Run) -> None:
    mapper, updates = mapped
    topo_map, grid = mapper.topo_map, floor_grid()
    assert not any(u.skipped for u in updates)
    assert edges_crossing_occupied(topo_map, grid) == []
    assert len(topo_map.connected_components()) == 1
    xy = np.array([(p.x, p.y) for p in topo_map.places.values()])
    placeholder = np.array([p.placeholder for p in topo_map.places.values()])
    row, col = grid.world_to_cell(xy[:, 0], xy[:, 1])
    assert np.all(grid.data[row[placeholder], col[placeholder]] == FREE)
    in_office_2 = (xy[:, 0] > 6) & (xy[:, 1] > 2.1)
    assert in_office_2.any() and placeholder[in_office_2].all()  # seen through its door, not entered
    in_office_1 = (xy[:, 0] < 5) & (xy[:, 1] > 2.1)
    assert (~placeholder[in_office_1]).any()  # entered
    # The corridor is covered along its whole length.
    along = np.arange(0.5, 11.6, 0.1)
    gaps = [np.hypot(xy[:, 0] - x, xy[:, 1] - 1.0).min() for x in along]
    assert max(gaps) <= 1.0


def test_every_visited_pose_has_a_place_in_reach(mapped: Run) -> None:
    mapper, updates = mapped
    for pose, update in zip(tour(), updates):
        place = mapper.topo_map.places[update.current_place]
        assert not place.placeholder
        assert np.hypot(place.x - pose[0], place.y - pose[1]) <= mapper.config.reach_radius + 1e-9


def test_diffs_replay_to_the_same_map() -> None:
    grid = floor_grid()
    mapper = TopologicalMapper(CATEGORIES)
    replica = TopoMap(CATEGORIES)
    revisions = []
    for i, pose in enumerate(tour()):
        evidence = np.roll([0.7, 0.1, 0.1, 0.1], i) if i % 3 == 0 else None
        update = mapper.update(grid, pose, evidence)
        update.apply_to(replica)
        revisions.append(update.revision)
    assert maps_close(replica, mapper.topo_map, atol=0.0)
    assert sum(p.evidence is not None for p in replica.places.values()) > 3
    assert revisions == sorted(revisions) and revisions[-1] == mapper.topo_map.revision


def test_reached_placeholder_becomes_visited_with_the_same_id() -> None:
    mapper, _ = run()
    topo_map = mapper.topo_map
    target = next(p for p in topo_map.places.values() if p.placeholder and p.x > 6 and p.y > 2.5)
    n_before = len(topo_map)
    path = np.array([[8.0, 1.0], [8.0, 2.05], [8.0, 2.6], [target.x, target.y]])
    updates = [mapper.update(None, p) for p in path]
    last = updates[-1]
    assert last.current_place == target.id
    assert not topo_map.places[target.id].placeholder
    assert (target.x, target.y) == (topo_map.places[target.id].x, topo_map.places[target.id].y)
    changed = [u for u in updates if any(p.id == target.id for p in u.changed_places)]
    assert changed and all(target.id not in (p.id for p in u.added_places) for u in updates)
    assert len(topo_map) >= n_before


def test_same_seed_same_map_and_reseeding_changes_it(mapped: Run) -> None:
    mapper, _ = mapped
    again, _ = run()
    assert _snapshot(again.topo_map) == _snapshot(mapper.topo_map)
    other, _ = run(MapperConfig(seed=7))
    assert _snapshot(other.topo_map) != _snapshot(mapper.topo_map)


@pytest.mark.parametrize("pad_x, pad_y", [(2.0, 1.0), (RES, 3 * RES)])  # whole blocks, and single cells
def test_grid_growing_and_moving_its_origin_keeps_the_map(pad_x: float, pad_y: float) -> None:
    mapper, _ = run()
    before = _snapshot(mapper.topo_map)
    grid = floor_grid()
    # SLAM grew the map to the left and down: a new origin and size, same world.
    pad_cols, pad_rows = int(round(pad_x / RES)), int(round(pad_y / RES))
    grown = np.full((grid.height + pad_rows, grid.width + pad_cols), UNKNOWN, dtype=np.int8)
    grown[pad_rows:, pad_cols:] = grid.data
    moved = OccupancyGrid(grown, RES, grid.origin_x - pad_cols * RES, grid.origin_y - pad_rows * RES)
    updates = [mapper.update(moved, tour()[-1])] + [mapper.update(None, p) for p in tour()[::-1][:20]]
    assert not any(u.skipped or u.removed_places or u.removed_edges for u in updates)
    assert _snapshot(mapper.topo_map)[0][: len(before[0])] == before[0]
    assert edges_crossing_occupied(mapper.topo_map, moved) == []


def test_map_grows_with_the_grid() -> None:
    """As a SLAM map fills in, placeholders appear where the grid became known."""
    full = floor_grid()
    partial = OccupancyGrid(full.data.copy(), RES, full.origin_x, full.origin_y)
    office_2 = slice(int(2.05 / RES) + 20, None), slice(int(5.9 / RES) + 20, int(10.1 / RES) + 20)
    partial.data[office_2] = UNKNOWN
    mapper = TopologicalMapper(CATEGORIES)
    corridor = tour()[tour()[:, 1] < 1.5]
    for p in corridor:
        mapper.update(partial, p)

    def in_office_2() -> list[int]:
        return [p.id for p in mapper.topo_map.places.values() if p.x > 6 and p.y > 2.2]

    assert in_office_2() == []
    updates = [mapper.update(full, p) for p in corridor[::-1]]
    assert in_office_2() and set(in_office_2()) <= {p.id for u in updates for p in u.added_places}


def test_patch_that_blocks_a_placeholder_removes_it() -> None:
    mapper, _ = run()
    topo_map = mapper.topo_map
    pose = np.array([8.0, 1.0])
    victim = next(p for p in topo_map.places.values() if p.placeholder and p.x > 6 and p.y > 2.5)
    neighbours = topo_map.neighbors(victim.id)
    # Furniture appears: a 0.6 m square of occupied cells on the placeholder.
    x0, y0 = victim.x - 0.3, victim.y - 0.3
    patch = OccupancyGrid(np.full((12, 12), OCCUPIED, dtype=np.int8), RES, x0 - (x0 + 1) % RES, y0 - (y0 + 1) % RES)
    update = mapper.update(GridPatch(patch), pose)
    assert victim.id in update.removed_places
    assert victim.id not in topo_map
    assert {tuple(sorted((victim.id, n))) for n in neighbours} <= set(update.removed_edges)
    assert edges_crossing_occupied(topo_map, mapper.grid) == []
    assert floor_grid().data[0, 0] == UNKNOWN  # the caller's grid was not written to
    assert mapper.grid.data[mapper.grid.world_to_cell(victim.x, victim.y)] == OCCUPIED


def test_evidence_accumulates_on_the_current_place() -> None:
    grid = floor_grid()
    mapper = TopologicalMapper(CATEGORIES)
    first = mapper.update(grid, (1.0, 1.0), [0.8, 0.2, 0.0, 0.0])
    place_id = first.current_place
    second = mapper.update(grid, (1.05, 1.0), np.array([0.6, 0.4, 0.5, 0.5]))
    assert second.current_place == place_id
    expected = np.array([0.8 * 0.6, 0.2 * 0.4, 0.0, 0.0])
    np.testing.assert_allclose(mapper.topo_map.places[place_id].evidence, expected / expected.sum(), atol=1e-12)
    assert [p.id for p in second.changed_places] == [place_id]


@pytest.mark.parametrize("d_n", [0.8, 1.5])
def test_place_separation_alone_scales_the_map(d_n: float) -> None:
    mapper, _ = run(MapperConfig(place_separation=d_n))
    assert abs(median_nearest_neighbour(mapper.topo_map) - d_n) <= 0.15
    assert edges_crossing_occupied(mapper.topo_map, floor_grid()) == []
    assert len(mapper.topo_map.connected_components()) == 1


def test_bad_inputs_raise_or_skip_without_touching_the_map(caplog: pytest.LogCaptureFixture) -> None:
    grid = floor_grid()
    mapper = TopologicalMapper(CATEGORIES)
    with pytest.raises(MapperInputError, match="no occupancy grid"):
        mapper.update(None, (1.0, 1.0))
    mapper.update(grid, (1.0, 1.0))
    before, revision = _snapshot(mapper.topo_map), mapper.topo_map.revision
    bad_calls = [
        ((grid, (np.nan, 1.0)), "non-finite"),
        ((grid, (1.0, np.inf, 0.0)), "non-finite"),
        ((grid, (1.0,)), "x, y"),
        ((grid, "here"), "numbers"),
        ((grid, (1.0, 1.0), [1.0, 0.0]), "evidence"),
        ((grid, (1.0, 1.0), [1.0, -1.0, 0.0, 0.0]), "evidence"),
        ((grid, (1.0, 1.0), [0.0, 0.0, 0.0, 0.0]), "evidence"),
        ((grid, (1.0, 1.0), [np.nan, 1.0, 0.0, 0.0]), "evidence"),
        ((np.zeros((10, 10)), (1.0, 1.0)), "OccupancyGrid"),
        ((GridPatch(OccupancyGrid(np.zeros((4, 4)), 0.1, 0.0, 0.0)), (1.0, 1.0)), "resolution"),
        ((GridPatch(OccupancyGrid(np.zeros((4, 4)), RES, 0.012, 0.0)), (1.0, 1.0)), "aligned"),
        ((GridPatch(OccupancyGrid(np.zeros((4, 4)), RES, 12.9, 0.0)), (1.0, 1.0)), "does not fit"),
    ]
    for args, message in bad_calls:
        with pytest.raises(MapperInputError, match=message):
            mapper.update(*args)
    with caplog.at_level(logging.WARNING):
        outside = mapper.update(grid, (50.0, 1.0))
        in_wall = mapper.update(grid, (3.0, -0.05))
    assert "outside the grid" in outside.skipped and "occupied" in in_wall.skipped
    assert outside.empty and in_wall.empty
    assert "skipped" in caplog.text
    assert _snapshot(mapper.topo_map) == before and mapper.topo_map.revision == revision
    assert mapper.update(None, (1.0, 1.0)).skipped is None  # still works


def test_an_all_unknown_grid_gives_just_the_robots_place() -> None:
    """A SLAM map before its first scan: nothing is known, so nothing is proposed."""
    mapper = TopologicalMapper(CATEGORIES)
    update = mapper.update(OccupancyGrid(np.full((100, 100), UNKNOWN, dtype=np.int8), RES), (2.0, 2.0))
    assert [p.placeholder for p in update.added_places] == [False]
    assert mapper.topo_map.num_edges == 0


def test_grid_from_flat_checks_what_nav_msgs_delivers() -> None:
    data = [0, 0, 100, -1, 49, 50]
    grid = grid_from_flat(data, 3, 2, 0.05, -1.0, 2.0)
    assert grid.data.tolist() == [[FREE, FREE, OCCUPIED], [UNKNOWN, FREE, OCCUPIED]]
    assert (grid.origin_x, grid.origin_y, grid.resolution) == (-1.0, 2.0, 0.05)
    with pytest.raises(MapperInputError, match="6 values for 4 x 2"):
        grid_from_flat(data, 4, 2, 0.05, 0.0, 0.0)
    with pytest.raises(MapperInputError, match="no cells"):
        grid_from_flat([], 0, 0, 0.05, 0.0, 0.0)
    with pytest.raises(MapperInputError, match="resolution"):
        grid_from_flat(data, 3, 2, 0.0, 0.0, 0.0)
    with pytest.raises(MapperInputError, match="-1"):
        grid_from_flat([0, 101, 0, 0, 0, 0], 3, 2, 0.05, 0.0, 0.0)


def test_config_rejects_nonsense() -> None:
    with pytest.raises(ValueError, match="place_separation"):
        MapperConfig(place_separation=0.0)
    with pytest.raises(ValueError, match="exclusion_fraction"):
        MapperConfig(exclusion_fraction=1.2)
    with pytest.raises(ValueError, match="finite"):
        MapperConfig(sigma=float("nan"))


def test_grids_and_poses_beyond_the_limits_are_refused_with_the_reason() -> None:
    data = [0] * 6
    for resolution in (1e-45, 1e-4, float("nan"), 50.0):
        with pytest.raises(MapperInputError, match="resolution"):
            grid_from_flat(data, 3, 2, resolution, 0.0, 0.0)
    for origin in ((1e20, 0.0), (float("nan"), 0.0), (-1e308, 1e300)):
        with pytest.raises(MapperInputError, match="origin"):
            grid_from_flat(data, 3, 2, 0.05, *origin)
    with pytest.raises(MapperInputError, match="exceed the limit"):
        grid_from_flat(data, 3, 2, 0.05, 0.0, 0.0, InputLimits(max_cells=5))
    limits = InputLimits()
    assert limits.pose_problem(1.0, 2.0, (0.0, 0.0, 0.6, 0.8)) is None
    assert "not finite" in limits.pose_problem(float("nan"), 0.0, (0.0, 0.0, 0.0, 1.0))
    assert "not a unit quaternion" in limits.pose_problem(0.0, 0.0, (0.0, 0.0, 0.0, 0.0))
    assert "rolls or pitches" in planar_rotation_problem((0.7071068, 0.0, 0.0, 0.7071068))
