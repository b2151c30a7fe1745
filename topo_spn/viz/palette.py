"""One colour per place category, shared by RViz markers and matplotlib figures.

Known labels get fixed, distinguishable colours; any other label gets a stable colour
from its name, so the same category looks the same in RViz and in every figure. (The
thesis-figure reproductions in :mod:`topo_spn.viz.place_grid_figures` use the thesis' own colours.)
"""

from __future__ import annotations

import zlib

RGB = tuple[float, float, float]

def _hex(code: str) -> RGB:
    return tuple(int(code[i : i + 2], 16) / 255.0 for i in (1, 3, 5))  # type: ignore[return-value]


# Raw COLD labels and the classes of the shipped category sets (classes reuse the colour of
# the raw label they are named after).
CATEGORY_COLORS: dict[str, RGB] = {
    name: _hex(code)
    for name, code in {
        "CR": "#1f77b4",
        "DW": "#d62728",
        "1PO": "#2ca02c",
        "2PO": "#98df8a",
        "MPO": "#17becf",
        "PRO": "#bcbd22",
        "LO": "#9edae5",
        "LAB": "#9467bd",
        "MR": "#ff7f0e",
        "KT": "#e377c2",
        "BA": "#8c564b",
        "PT": "#7f7f7f",
        "UT": "#c49c94",
        "UN": "#dddddd",
    }.items()
}
UNKNOWN_COLOR: RGB = (0.15, 0.15, 0.15)


def category_color(category: str | None) -> RGB:
    """RGB in [0, 1] of a category; ``None`` (unknown) is near-black."""
    if category is None:
        return UNKNOWN_COLOR
    if category in CATEGORY_COLORS:
        return CATEGORY_COLORS[category]
    h = zlib.crc32(category.encode())
    return (0.25 + 0.7 * ((h & 0xFF) / 255), 0.25 + 0.7 * (((h >> 8) & 0xFF) / 255), 0.25 + 0.7 * (((h >> 16) & 0xFF) / 255))
