from __future__ import annotations

import numpy as np

from topo_spn.graph.swap import swap_labels
from topo_spn.graph.topo_map import Place, TopoMap


def test_a_swap_exchanges_observed_categories_and_evidence_columns() -> None:
    topo_map = TopoMap(("DW", "CR", "1PO"))
    topo_map.add_place(Place(1, 0.0, 0.0, False, "CR"))
    topo_map.add_place(Place(2, 1.0, 0.0, False, None, np.array([0.1, 1.0, 0.4])))
    topo_map.add_place(Place(3, 2.0, 0.0, True))
    topo_map.add_edge(1, 2)
    result = swap_labels(topo_map, "CR", "1PO")
    assert result.places[1].category == "1PO" and result.places[3].category is None
    np.testing.assert_array_equal(result.places[2].evidence, [0.1, 0.4, 1.0])
    np.testing.assert_array_equal(topo_map.places[2].evidence, [0.1, 1.0, 0.4])  # the original stays
    assert result.edges() == topo_map.edges()
