"""The mapped-floor figure is written and is a PNG of the expected size."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from topo_spn.data.grid import FREE, OCCUPIED, OccupancyGrid
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.viz.mapped_floor import draw_mapped_floor


def test_draws_a_png(tmp_path: Path) -> None:
    from PIL import Image

    data = np.full((80, 120), FREE, dtype=np.int8)
    data[[0, -1], :] = data[:, [0, -1]] = OCCUPIED
    grid = OccupancyGrid(data, 0.05, 0.0, 0.0)
    topo_map = TopoMap(("CR",))
    topo_map.add_place(Place(0, 1.0, 2.0))
    topo_map.add_place(Place(1, 2.0, 2.0, placeholder=True))
    topo_map.add_edge(0, 1)
    out = tmp_path / "floor.png"
    draw_mapped_floor(grid, topo_map, out, path=np.array([[1.0, 2.0], [1.5, 2.0]]), title="test")
    with Image.open(out) as image:
        assert image.format == "PNG" and min(image.size) > 200
