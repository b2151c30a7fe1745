"""A picture of a mapped floor: places, placeholders and edges over the occupancy grid."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from topo_spn.data.grid import FREE, OCCUPIED, OccupancyGrid
from topo_spn.graph.topo_map import TopoMap
from topo_spn.viz.palette import category_color


def draw_mapped_floor(
    grid: OccupancyGrid,
    topo_map: TopoMap,
    out_path: Path | str,
    path: np.ndarray | None = None,
    title: str = "",
    margin: float = 2.0,
    dpi: int = 110,
    categories: Sequence[str | None] | None = None,
) -> None:
    """Write a PNG of the grid (cropped to the map plus ``margin`` m) with the map on top;
    ``path`` [T, 2] draws the robot's poses. With ``categories`` (one per place, map
    order: e.g. an inferred completion) places are coloured by category and placeholders
    drawn as rings of their category's colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    places = list(topo_map.places.values())
    xy = np.array([(p.x, p.y) for p in places]).reshape(-1, 2)
    extent_xy = xy if path is None else np.vstack([xy, np.asarray(path).reshape(-1, 2)])
    lo, hi = extent_xy.min(axis=0) - margin, extent_xy.max(axis=0) + margin
    (r0, r1), (c0, c1) = grid.world_to_cell(np.array([lo[0], hi[0]]), np.array([lo[1], hi[1]]))
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1) + 1, grid.height), min(int(c1) + 1, grid.width)
    crop = grid.data[r0:r1, c0:c1]
    image = np.full(crop.shape, 0.75)
    image[crop == FREE] = 1.0
    image[crop == OCCUPIED] = 0.0
    x0, y0 = grid.cell_to_world(r0, c0)
    extent = (x0 - grid.resolution / 2, x0 + (c1 - c0 - 0.5) * grid.resolution,
              y0 - grid.resolution / 2, y0 + (r1 - r0 - 0.5) * grid.resolution)

    width = hi[0] - lo[0]
    height = hi[1] - lo[1]
    scale = 7.0 / max(width, height)
    fig, ax = plt.subplots(figsize=(max(3.0, width * scale) + 0.5, max(3.0, height * scale) + 0.6))
    ax.imshow(image, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    index = {p.id: i for i, p in enumerate(places)}
    segments = [(xy[index[a]], xy[index[b]]) for a, b, _ in topo_map.edges()]
    ax.add_collection(LineCollection(segments, colors="tab:blue", linewidths=0.8, zorder=2))
    if path is not None:
        p = np.asarray(path).reshape(-1, 2)
        ax.plot(p[:, 0], p[:, 1], ".", color="tab:orange", markersize=2.5, zorder=3, label="robot poses")
    visited = np.array([not p.placeholder for p in places], dtype=bool)
    if categories is None:
        ax.scatter(xy[visited, 0], xy[visited, 1], s=16, c="tab:red", zorder=4, label="places (visited)")
        ax.scatter(xy[~visited, 0], xy[~visited, 1], s=16, facecolors="white", edgecolors="tab:green",
                   linewidths=1.2, zorder=4, label="placeholders")
    else:
        _draw_categories(ax, xy, visited, list(categories))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(out_path, dpi=dpi)
    plt.close(fig)


def _draw_categories(ax, xy: np.ndarray, visited: np.ndarray, categories: list[str | None]) -> None:
    """Places filled with their category's colour, placeholders as rings; one legend entry each."""
    colours = np.array([category_color(c) for c in categories]).reshape(-1, 3)
    ax.scatter(xy[visited, 0], xy[visited, 1], s=18, c=colours[visited], edgecolors="k", linewidths=0.3, zorder=4)
    ax.scatter(xy[~visited, 0], xy[~visited, 1], s=18, facecolors="white", edgecolors=colours[~visited],
               linewidths=1.4, zorder=4)
    for name in sorted({c for c in categories if c is not None}):
        ax.scatter([], [], s=18, color=category_color(name), label=name)
    ax.scatter([], [], s=18, facecolors="white", edgecolors="k", linewidths=1.2, label="placeholder (ring)")
