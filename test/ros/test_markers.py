"""RViz markers of a map: what each marker holds, from a small map worked out by hand."""

from __future__ import annotations

import pytest
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.ros.markers import map_markers
from topo_spn.viz.palette import category_color


def small_map() -> TopoMap:
    """Places 1 (CR) - 2 (DW) - 3 (placeholder) and 2 - 4 (1PO)."""
    topo_map = TopoMap(("DW", "CR", "1PO"))
    topo_map.add_place(Place(1, 0.0, 0.0, False, "CR"))
    topo_map.add_place(Place(2, 1.0, 0.0, False, "DW"))
    topo_map.add_place(Place(3, 2.0, 0.5, True, None))
    topo_map.add_place(Place(4, 1.0, 1.0, False, "1PO"))
    for a, b in ((1, 2), (2, 3), (2, 4)):
        topo_map.add_edge(a, b)
    return topo_map


def test_markers_hold_every_place_edge_colour_and_label() -> None:
    topo_map = small_map()
    order = topo_map.arrays().ids.tolist()
    shown = ["CR", "CR", "1PO", "1PO"]
    confidence = [0.5, 0.123, 0.05, 0.987]
    by_id = dict(zip(order, zip(shown, confidence)))
    markers = map_markers(topo_map, Time(sec=7), "map", shown, confidence, labels=True).markers
    assert markers[0].action == Marker.DELETEALL
    kinds = {m.ns: m for m in markers[1:]}
    assert set(kinds) == {"places", "placeholders", "edges", "labels"}
    assert all(m.header.frame_id == "map" and m.header.stamp.sec == 7 for m in markers)
    places, placeholders, edges = kinds["places"], kinds["placeholders"], kinds["edges"]
    assert [(p.x, p.y) for p in places.points] == [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]
    assert [(p.x, p.y) for p in placeholders.points] == [(2.0, 0.5)]
    xy_to_id = {(p.x, p.y): p.id for p in topo_map.places.values()}
    for marker in (places, placeholders):
        for point, colour in zip(marker.points, marker.colors):
            category, c = by_id[xy_to_id[(point.x, point.y)]]
            assert (colour.r, colour.g, colour.b) == pytest.approx(category_color(category))
            assert colour.a == pytest.approx(round(max(0.2, c), 2))  # opacity floored at 0.2, rounded
    ends = [(xy_to_id[(p.x, p.y)], p.z) for p in edges.points]
    pairs = {frozenset((ends[i][0], ends[i + 1][0])) for i in range(0, len(ends), 2)}
    assert len(ends) == 6 and pairs == {frozenset(e) for e in ((1, 2), (2, 3), (2, 4))}
    assert all(z == pytest.approx(0.05) for _, z in ends)
    labels = [m.text for m in markers if m.ns == "labels"]
    assert sorted(labels) == sorted(f"{i}:{by_id[i][0]}" for i in order)


def test_markers_of_a_map_without_edges_or_categories() -> None:
    """An edgeless map has no edge marker; without categories, places show their own."""
    topo_map = TopoMap(("DW", "CR"))
    topo_map.add_place(Place(5, 3.0, 4.0, False, "DW"))
    markers = map_markers(topo_map, Time()).markers
    assert [m.ns for m in markers[1:]] == ["places"]
    colour = markers[1].colors[0]
    assert (colour.r, colour.g, colour.b, colour.a) == pytest.approx((*category_color("DW"), 1.0))
