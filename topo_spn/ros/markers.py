"""RViz markers of topological and semantic maps (as slam_toolbox / nav2_route draw graphs).

One MarkerArray per map: a DELETEALL first (so markers of removed places vanish), then
places and placeholders as SPHERE_LISTs coloured by category, edges as one LINE_LIST, and
optionally a text label per place. One namespace per kind, stable ids, in the map frame.

Building the array is per-place interpreter work, so it makes as few messages as it can:
places of one colour share one ColorRGBA (opacity rounded to 0.01) and the edges' ends
share one Point per place. At 9,580 places and 16,102 edges that took the array from 160
to 27 ms (one thread; serialising it takes another 27 ms).
"""

from __future__ import annotations

from collections.abc import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from topo_spn.graph.topo_map import TopoMap
from topo_spn.viz.palette import category_color

PLACE_DIAMETER_M = 0.3
PLACEHOLDER_DIAMETER_M = 0.2
EDGE_WIDTH_M = 0.04


def _rgba(rgb: tuple[float, float, float], alpha: float) -> ColorRGBA:
    return ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)


def _marker(ns: str, marker_type: int, stamp: Time, frame_id: str) -> Marker:
    marker = Marker(ns=ns, id=0, type=marker_type, action=Marker.ADD)
    marker.header.stamp, marker.header.frame_id = stamp, frame_id
    marker.pose.orientation.w = 1.0
    return marker


def map_markers(
    topo_map: TopoMap,
    stamp: Time,
    frame_id: str = "map",
    categories: Sequence[str | None] | None = None,
    confidence: Sequence[float] | None = None,
    labels: bool = False,
) -> MarkerArray:
    """Markers of ``topo_map``; places coloured by ``categories`` (default: the observed ones),
    with opacity ``confidence`` (default opaque)."""
    arrays = topo_map.arrays()  # not the map's dicts: a map read from a message has none yet
    names = topo_map.categories
    shown = [None if i < 0 else names[i] for i in arrays.category_index.tolist()] if categories is None else list(categories)
    alpha = [1.0] * arrays.num_places if confidence is None else [round(max(0.2, float(c)), 2) for c in confidence]
    xy = arrays.positions.tolist()
    clear = Marker(action=Marker.DELETEALL)
    clear.header.stamp, clear.header.frame_id = stamp, frame_id
    result = [clear]
    colours: dict[tuple[str | None, float], ColorRGBA] = {}  # one message per colour, shared by its places
    for ns, placeholder, size in (("places", False, PLACE_DIAMETER_M), ("placeholders", True, PLACEHOLDER_DIAMETER_M)):
        marker = _marker(ns, Marker.SPHERE_LIST, stamp, frame_id)
        marker.scale.x = marker.scale.y = marker.scale.z = size
        for (x, y), flag, category, a in zip(xy, arrays.placeholder.tolist(), shown, alpha):
            if flag == placeholder:
                marker.points.append(Point(x=x, y=y, z=0.1))
                if (colour := colours.get((category, a))) is None:
                    colour = colours[(category, a)] = _rgba(category_color(category), a)
                marker.colors.append(colour)
        if marker.points:
            result.append(marker)
    edges = _marker("edges", Marker.LINE_LIST, stamp, frame_id)
    edges.scale.x = EDGE_WIDTH_M
    edges.color = ColorRGBA(r=0.3, g=0.3, b=0.3, a=0.8)
    if arrays.edges.size:  # every edge's two ends, each place's end point made once
        ends = [Point(x=x, y=y, z=0.05) for x, y in xy]
        edges.points.extend(ends[i] for i in arrays.edges.ravel().tolist())
        result.append(edges)
    if labels:
        for index, (place_id, (x, y), category) in enumerate(zip(arrays.ids.tolist(), xy, shown)):
            text = _marker("labels", Marker.TEXT_VIEW_FACING, stamp, frame_id)
            text.id = index
            text.pose.position = Point(x=x, y=y, z=0.4)
            text.scale.z = 0.25
            text.color = ColorRGBA(r=0.0, g=0.0, b=0.0, a=1.0)
            text.text = f"{place_id}:{category or '?'}"
            result.append(text)
    return MarkerArray(markers=result)
