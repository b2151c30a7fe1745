"""Projection of maps onto the place grid and back: thesis equation, collisions, crops."""

from __future__ import annotations

import numpy as np
import pytest

from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.place_grid.projection import (
    LATENT,
    OUTSIDE,
    CellStates,
    GridSpec,
    PlaceGridError,
    grid_origin,
    project_map,
)

CLASSES = ("DW", "CR", "1PO", "2PO")
STATES = CellStates(CLASSES)
EMPTY = STATES.empty


def make_map(places: list[tuple[float, float, str | None]], categories: tuple[str, ...] = CLASSES) -> TopoMap:
    topo_map = TopoMap(categories)
    for i, (x, y, category) in enumerate(places):
        topo_map.add_place(Place(i, x, y, category=category))
    return topo_map


def test_grid_spec_and_states_validate() -> None:
    assert GridSpec().num_cells == 150 and GridSpec().resolution == 1.5
    with pytest.raises(PlaceGridError):
        GridSpec(rows=0)
    with pytest.raises(PlaceGridError):
        GridSpec(resolution=-1.0)
    with pytest.raises(PlaceGridError):
        CellStates(("CR", "UN"))
    assert STATES.num_states == 5 and STATES.names[-1] == "UN"


def test_thesis_equation_rows_follow_y_and_origin_is_the_minimum() -> None:
    topo_map = make_map([(10.0, -5.0, "CR"), (11.6, -5.0, "DW"), (10.2, -1.9, "1PO")])
    grid = project_map(topo_map, GridSpec(rows=4, cols=3, resolution=1.5), STATES)
    assert grid.origin == (10.0, -5.0)
    # floor((p - p_min) / r): (0, 0) -> cell (row 0, col 0); (1.6, 0) -> col 1; (0.2, 3.1) -> row 2.
    assert grid.place_cell.tolist() == [0, 1, 2 * 3 + 0]
    image = np.full((4, 3), EMPTY)
    image[0, 0], image[0, 1], image[2, 0] = 1, 0, 2
    np.testing.assert_array_equal(grid.image(), image)


def test_empty_cells_take_the_unknown_value_and_unlabelled_places_are_latent() -> None:
    topo_map = make_map([(0.0, 0.0, "CR"), (2.0, 0.0, None)])
    grid = project_map(topo_map, GridSpec(rows=2, cols=2), STATES)
    assert grid.values.tolist() == [1, LATENT, EMPTY, EMPTY]
    np.testing.assert_array_equal(grid.evidence[0], np.eye(5)[1])
    np.testing.assert_array_equal(grid.evidence[1], [1, 1, 1, 1, 0])  # a place: any class, not empty
    np.testing.assert_array_equal(grid.evidence[2], np.eye(5)[EMPTY])
    assert grid.cell_place.tolist() == [0, 1, OUTSIDE, OUTSIDE]


def test_unknown_class_places_take_the_unknown_value() -> None:
    topo_map = make_map([(0.0, 0.0, "UN"), (2.0, 0.0, "2PO"), (4.0, 0.0, None)], categories=CLASSES + ("UN",))
    grid = project_map(topo_map, GridSpec(rows=1, cols=3), STATES)
    assert grid.values.tolist() == [EMPTY, 3, LATENT]
    # With the unknown class in the map's categories an unlabelled place may be of it.
    np.testing.assert_array_equal(grid.evidence[2], np.ones(5))
    with pytest.raises(PlaceGridError, match="KT"):
        project_map(make_map([(0.0, 0.0, "KT")], categories=("KT",)), GridSpec(), STATES)


def test_a_query_uses_soft_evidence_and_leaves_placeholders_unobserved() -> None:
    topo_map = make_map([(0.0, 0.0, None), (2.0, 0.0, "CR")])
    topo_map.update_place(Place(0, 0.0, 0.0, evidence=np.array([0.1, 0.2, 0.4, 0.3])))
    topo_map.update_place(Place(1, 2.0, 0.0, placeholder=True, category="CR"))
    truth = project_map(topo_map, GridSpec(rows=1, cols=2), STATES)
    assert truth.values.tolist() == [LATENT, 1]  # labels: the placeholder's label is ground truth
    query = project_map(topo_map, GridSpec(rows=1, cols=2), STATES, as_query=True)
    assert query.values.tolist() == [LATENT, LATENT]
    np.testing.assert_allclose(query.evidence[0], [0.25, 0.5, 1.0, 0.75, 0.0])
    np.testing.assert_array_equal(query.evidence[1], [1, 1, 1, 1, 0])


def test_collision_picks_the_place_nearest_the_cell_centre() -> None:
    # Cell (0, 0) of a 1.5 m grid has its centre at (0.75, 0.75) relative to the origin.
    topo_map = make_map([(0.0, 0.0, "CR"), (0.7, 0.8, "DW"), (1.4, 1.4, "1PO")])
    grid = project_map(topo_map, GridSpec(rows=2, cols=2), STATES)
    assert grid.cell_place[0] == 1 and grid.values[0] == 0
    assert grid.place_cell.tolist() == [0, 0, 0]


def test_collision_prefers_the_highest_phi_i_score() -> None:
    topo_map = make_map([(0.0, 0.0, "CR"), (0.7, 0.8, "DW"), (1.4, 1.4, "1PO")])
    grid = project_map(topo_map, GridSpec(rows=2, cols=2), STATES, scores=np.array([0.2, 0.5, 0.9]))
    assert grid.cell_place[0] == 2 and grid.values[0] == 2
    with pytest.raises(PlaceGridError, match="phi_I"):
        project_map(topo_map, GridSpec(), STATES, scores=np.ones(2))


def test_inverse_mapping_gives_collided_places_their_cell_and_skips_outside_places() -> None:
    topo_map = make_map([(0.0, 0.0, None), (0.3, 0.2, None), (1.6, 0.0, "CR"), (9.0, 0.0, "CR")])
    grid = project_map(topo_map, GridSpec(rows=1, cols=2), STATES)
    assert grid.place_cell.tolist() == [0, 0, 1, OUTSIDE]
    np.testing.assert_array_equal(grid.to_places(np.array([3, 1])), [3, 3, 1, OUTSIDE])
    beliefs = grid.to_places(np.array([[0.1, 0.9], [0.8, 0.2]]), fill=np.nan)
    np.testing.assert_array_equal(beliefs[:3], [[0.1, 0.9], [0.1, 0.9], [0.8, 0.2]])
    assert np.isnan(beliefs[3]).all()
    with pytest.raises(PlaceGridError):
        grid.to_places(np.zeros(3))


def test_a_map_that_fits_keeps_the_thesis_origin() -> None:
    positions = np.array([[3.0, 4.0], [5.0, 9.0], [17.0, 25.0]])
    np.testing.assert_array_equal(grid_origin(positions, GridSpec(rows=15, cols=10)), [3.0, 4.0])


def test_a_large_map_is_cropped_by_whole_cells_to_cover_the_most_places() -> None:
    # Eight places in a column 1 m apart; a 3-row window at 1 m covers 3 of them anywhere, so
    # the smallest shift wins; adding a cluster near the top moves the window there.
    column = np.stack([np.zeros(8), np.arange(8.0)], axis=1)
    spec = GridSpec(rows=3, cols=1, resolution=1.0)
    np.testing.assert_array_equal(grid_origin(column, spec), [0.0, 0.0])
    cluster = np.array([[0.2, 6.1], [0.4, 6.3], [0.1, 7.2]])
    np.testing.assert_allclose(grid_origin(np.vstack([column, cluster]), spec), [0.0, 5.0])


def test_projection_commutes_with_translation() -> None:
    rng = np.random.default_rng(3)
    places = [(float(x), float(y), CLASSES[i % 4]) for i, (x, y) in enumerate(rng.uniform(0, 30, (60, 2)))]
    shifted = [(x + 101.37, y - 55.21, c) for x, y, c in places]
    a = project_map(make_map(places), GridSpec(), STATES)
    b = project_map(make_map(shifted), GridSpec(), STATES)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.place_cell, b.place_cell)


def test_an_empty_map_gives_an_empty_grid() -> None:
    grid = project_map(TopoMap(CLASSES), GridSpec(rows=2, cols=2), STATES)
    assert grid.values.tolist() == [EMPTY] * 4 and grid.place_cell.size == 0
