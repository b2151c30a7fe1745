"""The thesis' place-grid figures (section 5) as PNG files, drawn with matplotlib (Agg).

Colours follow the thesis captions. Grids (map-completion figure): light blue = unknown,
light green = corridor, cyan = doorway, yellow = small office, orange = large office, dark
blue = occluded. Topological maps (map-update figure): red = corridor, cyan = doorway, blue =
small office, green = large office, grey = missing category. Novelty bars: blue = training
convergence likelihood, green = swapped training maps, red = swapped validation maps.
Classes the thesis does not name (other category sets) take the shared palette's colours.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from topo_spn.graph.topo_map import TopoMap  # noqa: E402
from topo_spn.models.place_grid.projection import LATENT, CellStates  # noqa: E402
from topo_spn.viz.palette import RGB, category_color  # noqa: E402

GRID_COLORS: dict[str, RGB] = {
    "unknown": (0.68, 0.85, 0.96),  # light blue
    "CR": (0.60, 0.93, 0.56),  # light green
    "DW": (0.00, 0.90, 0.90),  # cyan
    "1PO": (1.00, 0.92, 0.20),  # yellow
    "2PO": (1.00, 0.60, 0.10),  # orange
    "occluded": (0.05, 0.10, 0.45),  # dark blue
}
MAP_COLORS: dict[str, RGB] = {
    "CR": (0.85, 0.10, 0.10),  # red
    "DW": (0.00, 0.80, 0.80),  # cyan
    "1PO": (0.10, 0.25, 0.90),  # blue
    "2PO": (0.10, 0.65, 0.15),  # green
    "missing": (0.60, 0.60, 0.60),  # grey
}
CONVERGED_COLOR, TRAINING_COLOR, VALIDATION_COLOR = "tab:blue", "tab:green", "tab:red"


@dataclass(frozen=True)
class CompletionExample:
    """One triplet of the map-completion figure: ground-truth, query and completed cells
    ([rows, cols] state indices; the query has :data:`LATENT` where occluded)."""

    truth: np.ndarray
    query: np.ndarray
    completed: np.ndarray
    title: str = ""


@dataclass(frozen=True)
class MapUpdateExample:
    """One example of the map-update figure: a map completed through its grid (thesis Fig.
    "place grid updates the map")."""

    title: str
    query: TopoMap
    query_grid: np.ndarray  # [rows, cols], LATENT where the category is hidden
    completed: TopoMap
    completed_grid: np.ndarray  # [rows, cols] MPE


def grid_colormap(states: CellStates) -> ListedColormap:
    """Colours of the state indices 0..C (unknown last), then the occluded colour."""
    colors = [GRID_COLORS.get(c, category_color(c)) for c in states.classes]
    return ListedColormap([*colors, GRID_COLORS["unknown"], GRID_COLORS["occluded"]])


def _draw_grid(ax: plt.Axes, image: np.ndarray, states: CellStates, title: str) -> None:
    shown = np.where(image == LATENT, states.num_states, image)
    ax.imshow(shown, cmap=grid_colormap(states), vmin=-0.5, vmax=states.num_states + 0.5, origin="lower")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=7)


def _grid_legend(states: CellStates) -> list[Patch]:
    cmap = grid_colormap(states)
    labels = [*states.classes, "unknown", "occluded"]
    return [Patch(color=cmap(i), label=label) for i, label in enumerate(labels)]


def plot_likelihood_curves(histories: Sequence[np.ndarray], path: Path, title: str = "") -> Path:
    """Mean +- std over folds of the training log-likelihood per iteration (thesis Fig. 'likelihood')."""
    length = min(len(h) for h in histories)
    curves = np.stack([np.asarray(h[:length], dtype=np.float64) for h in histories])
    mean, std = curves.mean(axis=0), curves.std(axis=0)
    steps = np.arange(length)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(steps, mean, color="tab:blue", label=f"mean over {len(histories)} folds")
    ax.fill_between(steps, mean - std, mean + std, color="tab:blue", alpha=0.25, label="± 1 std")
    ax.set_xlabel("training epoch (0: initial weights)")
    ax.set_ylabel("mean log-likelihood per map")
    ax.set_title(title or "Training likelihood of the place-grid SPN")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_completion(
    training: Sequence[CompletionExample],
    validation: Sequence[CompletionExample],
    states: CellStates,
    path: Path,
) -> Path:
    """Rows of (ground truth, query, MPE) triplets: training maps left, validation right."""
    rows = max(len(training), len(validation))
    fig, axes = plt.subplots(rows, 6, figsize=(8.5, 2.4 * rows + 0.6), squeeze=False)
    for row in range(rows):
        for side, examples in enumerate((training, validation)):
            for k, (name, image) in enumerate(zip(("truth", "query", "MPE"), _triplet(examples, row))):
                ax = axes[row, 3 * side + k]
                if image is None:
                    ax.axis("off")
                    continue
                _draw_grid(ax, image, states, f"{examples[row].title}\n{name}" if k == 1 else name)
    fig.text(0.27, 0.995, "training maps", ha="center", va="top", fontsize=9)
    fig.text(0.75, 0.995, "validation maps", ha="center", va="top", fontsize=9)
    fig.add_artist(plt.Line2D([0.5, 0.5], [0.02, 0.97], color="black", lw=1))
    fig.legend(handles=_grid_legend(states), loc="lower center", ncol=states.num_states + 1, fontsize=7)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return _save(fig, path)


def _triplet(examples: Sequence[CompletionExample], row: int) -> tuple[np.ndarray | None, ...]:
    if row >= len(examples):
        return (None, None, None)
    e = examples[row]
    return (e.truth, e.query, e.completed)


def plot_novelty(
    converged: float,
    training: Mapping[str, tuple[float, float]],
    validation: Mapping[str, tuple[float, float]],
    path: Path,
) -> Path:
    """Mean log-likelihood (± std over folds) per swap, training (green) and validation (red),
    next to the training convergence likelihood (blue) (thesis Fig. 'novelty')."""
    names = list(training)
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    ax.bar([0], [converged], width=0.5, color=CONVERGED_COLOR, label="training (converged)")
    x = np.arange(1, len(names) + 1)
    for offset, values, color, label in (
        (-0.2, training, TRAINING_COLOR, "training maps"),
        (0.2, validation, VALIDATION_COLOR, "validation maps"),
    ):
        means = [values[n][0] for n in names]
        stds = [values[n][1] for n in names]
        ax.bar(x + offset, means, width=0.4, yerr=stds, capsize=3, color=color, label=label)
    ax.set_xticks([0, *x], ["trained", *names])
    ax.set_ylabel("mean log-likelihood per map")
    ax.set_title("Novel structure detection (swapped classes)")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_map_update(updates: Sequence[MapUpdateExample], states: CellStates, path: Path) -> Path:
    """Per update, top: query grid and map (grey = missing); bottom: the grid's MPE and the
    map filled in from it."""
    fig, axes = plt.subplots(2, 2 * len(updates), figsize=(4.6 * len(updates), 5.2), squeeze=False)
    for col, u in enumerate(updates):
        for row, (topo_map, image, label) in enumerate(
            ((u.query, u.query_grid, "query"), (u.completed, u.completed_grid, "inferred"))
        ):
            _draw_grid(axes[row, 2 * col], image, states, f"{u.title}: {label} grid")
            _draw_map(axes[row, 2 * col + 1], topo_map, f"{u.title}: {label} map")
    handles = [Patch(color=c, label=f"map: {n}") for n, c in MAP_COLORS.items()]
    grid_handles = [Patch(color=h.get_facecolor(), label=f"grid: {h.get_label()}") for h in _grid_legend(states)]
    fig.legend(handles=handles + grid_handles, loc="lower center", ncol=6, fontsize=7)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return _save(fig, path)


def plot_rotation(rotation: Mapping[str, Mapping[str, Mapping[str, Any]]], orientations: int, path: Path) -> Path:
    """Mean log-likelihood and hidden-place accuracy per rotation angle, plain grid SPN vs
    the rotation-invariant SPN (``rotation``: angle -> model -> metric -> {mean, std})."""
    angles = list(rotation)
    x = np.arange(len(angles))
    series = (
        ("plain", "plain grid SPN", "tab:gray", -0.2),
        ("rotation-invariant", f"rotation-invariant (k={orientations})", "tab:purple", 0.2),
    )
    panels = (("log_likelihood", "mean log-likelihood per map"), ("accuracy", "hidden-place accuracy"))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, (metric, ylabel) in zip(axes, panels):
        for model, label, color, offset in series:
            stats = [rotation[a][model][metric] for a in angles]
            means, stds = [s["mean"] for s in stats], [s["std"] for s in stats]
            ax.bar(x + offset, means, width=0.4, yerr=stds, capsize=2, color=color, label=label)
        ax.set_xticks(x, [f"{a}°" for a in angles], fontsize=7)
        ax.set_xlabel("map rotation")
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axes[1].set_ylim(0, 1)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7)
    fig.suptitle("Rotated held-out maps", fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return _save(fig, path)


def _draw_map(ax: plt.Axes, topo_map: TopoMap, title: str) -> None:
    arrays = topo_map.arrays()
    xy = arrays.positions
    for a, b in arrays.edges:
        ax.plot(xy[[a, b], 0], xy[[a, b], 1], color="0.75", lw=0.6, zorder=1)
    names = [None if i < 0 else topo_map.categories[i] for i in arrays.category_index]
    colors = [MAP_COLORS["missing"] if n is None else MAP_COLORS.get(n, category_color(n)) for n in names]
    ax.scatter(xy[:, 0], xy[:, 1], c=colors, s=14, zorder=2, edgecolors="black", linewidths=0.3)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=7)


def _save(fig: plt.Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path
