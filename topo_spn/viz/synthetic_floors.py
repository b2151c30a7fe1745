"""A figure of generated floors (docs/synthetic_floors.png): to see at a glance what the
generator makes, and to spot implausible floors when changing it."""

from __future__ import annotations

import io
from collections.abc import Sequence as SequenceOf
from pathlib import Path

import numpy as np

from topo_spn.data.grid import FREE, OCCUPIED
from topo_spn.data.sequence import Sequence
from topo_spn.viz.palette import category_color


def draw_floors(sequences: SequenceOf[Sequence], path: Path | str, columns: int = 2, dpi: int = 110) -> Path:
    """Draw each sequence in its own panel and save the figure as a PNG at ``path``: grid in
    grey, room outlines and places coloured by category, placeholders hollow, edges, and
    the tour as a thin line. The PNG has a 256-colour palette: the figure's flat colours
    survive it, and the file is a third of the size (it is committed to the docs)."""
    import matplotlib
    from PIL import Image

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    rows = int(np.ceil(len(sequences) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(6.0 * columns, 4.6 * rows), squeeze=False)
    for ax, seq in zip(axes.ravel(), sequences):
        _draw_one(ax, seq)
    for ax in axes.ravel()[len(sequences) :]:
        ax.set_axis_off()
    used = sorted({p.category for s in sequences for p in s.topo_map.places.values() if p.category})
    handles = [Line2D([], [], marker="o", ls="", color=category_color(c), label=c) for c in used]
    handles.append(Line2D([], [], marker="o", ls="", mfc="none", color="k", label="placeholder"))
    handles.append(Line2D([], [], color="#444444", lw=0.8, label="tour"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 8), frameon=False, fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.open(buffer).convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(path, format="PNG", optimize=True)
    return path


def _draw_one(ax, seq: Sequence) -> None:
    from matplotlib.collections import LineCollection

    grid = seq.grid
    shade = np.full(grid.data.shape, 0.82)  # unknown
    shade[grid.data == FREE] = 1.0
    shade[grid.data == OCCUPIED] = 0.15
    extent = (
        grid.origin_x,
        grid.origin_x + grid.width * grid.resolution,
        grid.origin_y,
        grid.origin_y + grid.height * grid.resolution,
    )
    ax.imshow(shade, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    outlines = [np.vstack([room.outline, room.outline[:1]]) for room in seq.rooms]
    colours = [category_color(room.category) for room in seq.rooms]
    ax.add_collection(LineCollection(outlines, colors=colours, linewidths=0.8, alpha=0.7))
    ax.plot(seq.poses[:, 1], seq.poses[:, 2], color="#444444", lw=0.5, alpha=0.6)
    arrays = seq.topo_map.arrays()
    ax.add_collection(LineCollection(arrays.positions[arrays.edges], colors="#555555", linewidths=0.5))
    places = list(seq.topo_map.places.values())
    filled = [p for p in places if not p.placeholder]
    hollow = [p for p in places if p.placeholder]
    ax.scatter(
        [p.x for p in filled],
        [p.y for p in filled],
        s=14,
        c=[category_color(p.category) for p in filled],
        edgecolors="k",
        linewidths=0.3,
        zorder=3,
    )
    ax.scatter([p.x for p in hollow], [p.y for p in hollow], s=14, facecolors="none", edgecolors="k", lw=0.7, zorder=3)
    ax.set_title(
        f"{seq.name}: {len(places)} places ({len(hollow)} placeholders), {seq.topo_map.num_edges} edges", fontsize=9
    )
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
