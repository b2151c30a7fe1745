"""TopoMap <-> TopologicalMap / SemanticMap conversion, and rejection of malformed
messages (no DDS needed)."""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
from fixtures.example_map import example_map

from topo_spn.data.msg_types import semantic_map_from_msg
from topo_spn.graph.topo_map import Place, TopoMap, maps_close
from topo_spn.models.loading import Beliefs
from topo_spn.ros.conversions import MessageError, msg_to_topo_map, semantic_map_msg, topo_map_to_msg


def test_round_trip_preserves_the_map():
    topo_map = example_map()
    topo_map.update_place(Place(3, topo_map.places[3].x, topo_map.places[3].y, evidence=np.array([0.1, 0.2, 0.3, 0.4])))
    msg = topo_map_to_msg(topo_map)
    assert msg.header.frame_id == "map"
    assert len(msg.place_ids) == 7 and len(msg.edge_a) == 7
    assert len(msg.place_evidence) == 7 * 4 and list(msg.place_has_evidence) == [int(p.evidence is not None) for p in topo_map.places.values()]
    back = msg_to_topo_map(msg)
    assert maps_close(topo_map, back)
    assert back.revision == topo_map.revision
    plain = example_map()
    for p in list(plain.places.values()):
        plain.update_place(Place(p.id, p.x, p.y, p.placeholder, p.category))
    without = topo_map_to_msg(plain)  # no place has evidence: both arrays empty
    assert len(without.place_evidence) == 0 and len(without.place_has_evidence) == 0
    assert maps_close(plain, msg_to_topo_map(without))


def _append(field: str, value) -> callable:
    return lambda m: getattr(m, field).append(value)


@pytest.mark.parametrize(
    ("corrupt", "reason"),
    [
        (lambda m: (_append("edge_a", 1)(m), _append("edge_b", 99)(m), _append("edge_cost", 1.0)(m)), "unknown place 99"),
        (lambda m: m.place_x.__setitem__(0, math.nan), "non-finite position"),
        (lambda m: m.place_category.__setitem__(1, 7), "category index 7 of 4 categories"),
        (lambda m: setattr(m, "place_evidence", array.array("f", [0.5, 0.5])), "place_evidence 2 values"),
        (lambda m: m.place_ids.__setitem__(1, m.place_ids[0]), "already exists"),
        (lambda m: (_append("edge_a", 3)(m), _append("edge_b", 3)(m), _append("edge_cost", 0.0)(m)), "self-loop"),
        (lambda m: m.place_y.pop(), "place_y has 6 entries for 7 places"),
        (lambda m: m.edge_cost.pop(), "edge_a, edge_b and edge_cost have 7, 7 and 6 entries"),
        (lambda m: m.edge_cost.__setitem__(0, -1.0), "invalid cost"),
    ],
)
def test_malformed_messages_are_rejected_with_the_reason(corrupt, reason):
    msg = topo_map_to_msg(example_map())
    if reason.startswith("place_evidence"):
        msg.place_has_evidence = array.array("B", [0] * 7)
        reason = "place_has_evidence has 7 entries and place_evidence 2 values"
    corrupt(msg)
    with pytest.raises(MessageError, match=reason):
        msg_to_topo_map(msg)


def test_arrays_from_a_message_equal_the_arrays_the_map_builds_itself():
    """``TopoMap.from_arrays`` (the reader's fast path) sets the map's dense arrays itself:
    they must be exactly what building them from its dicts gives, repeated edges included."""
    rng = np.random.default_rng(0)
    topo_map = example_map()
    msg = topo_map_to_msg(topo_map)
    order = rng.permutation(len(msg.edge_a))  # edges in another order, one of them twice
    for name in ("edge_a", "edge_b", "edge_cost"):
        values = list(getattr(msg, name))
        setattr(msg, name, array.array(getattr(msg, name).typecode, [values[i] for i in order] + [values[order[0]]]))
    msg.edge_cost[-1] = 9.5  # the repeat re-costs the edge
    read = msg_to_topo_map(msg)
    fast = read.arrays()
    read._arrays = None
    slow = read.arrays()
    for field in ("ids", "positions", "placeholder", "category_index", "evidence", "has_evidence", "edges", "costs"):
        np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field), err_msg=field)
    assert 9.5 in fast.costs.tolist()


def test_a_map_read_from_a_message_builds_its_dicts_only_when_asked():
    """Inference reads only the arrays; the places and edges as dicts (one interpreter step
    each) are built on first use, and are then the map the message was made from."""
    topo_map = example_map()
    read = msg_to_topo_map(topo_map_to_msg(topo_map))
    assert read._pending is not None and len(read) == len(topo_map) and read.arrays().num_places == len(topo_map)
    assert read._pending is not None  # still not built
    assert maps_close(read, topo_map) and read._pending is None
    plain = TopoMap(("CR", "DW"))
    for place_id in (3, 1):
        plain.add_place(Place(place_id, float(place_id), 0.0, False, "CR"))
    plain.add_edge(3, 1, 2.0)
    assert msg_to_topo_map(topo_map_to_msg(plain)) == plain  # equality builds the dicts first
    read.add_place(Place(99, 0.0, 0.0, True))  # a change after the fact rebuilds the arrays
    assert read.arrays().num_places == len(topo_map) + 1


def test_semantic_map_carries_the_beliefs_as_arrays():
    topo_map = example_map()
    source = topo_map_to_msg(topo_map)
    ids = np.array(list(topo_map.places))
    best = [0, 1, 2, 3, 0, 3, 3]  # the marginals' most probable class, unlike the MPE at places 2, 4 and 5
    marginals = np.full((7, 4), 0.1)
    marginals[np.arange(7), best] = 0.7
    mpe = ["DW", "CR", None, "1PO", "2PO", "CR", "2PO"]
    beliefs = Beliefs(ids, topo_map.categories, marginals, mpe, np.arange(7.0), -3.5, 0.5)
    answer = semantic_map_from_msg(semantic_map_msg(source, beliefs, "template"))
    np.testing.assert_array_equal(answer.place_ids, ids)
    np.testing.assert_allclose(answer.probabilities, marginals)
    assert answer.most_likely == mpe and answer.categories == topo_map.categories
    assert answer.most_likely_by_id() == dict(zip(ids.tolist(), mpe))
    assert answer.most_probable_by_id() == {int(pid): topo_map.categories[c] for pid, c in zip(ids, best)}
    np.testing.assert_allclose(answer.place_novelty, np.arange(7.0))
