"""Benchmark and quality report of the topological mapper (prints numbers; not a test).

    .venv/bin/python bench/mapper.py                 # time per update, COLD-size grid and 2x / 4x
    .venv/bin/python bench/mapper.py --quality       # per-floor checks on the COLD floors
    .venv/bin/python bench/mapper.py --quality --all # ... on every COLD sequence
    .venv/bin/python bench/mapper.py --figure docs/mapped_floor.png
    .venv/bin/python bench/mapper.py --classifier    # ... plus place-classifier evidence per update

Timing: a tour of ~100 poses (a COLD sequence's place positions, driven every 0.5 m) over a
4992 x 4992 COLD grid, then over the same grid tiled to 2x and 4x the cells (the tour in the
first tile): an update works in a window around the robot, so its time must not grow; nor
along the whole tour as the map fills up. Without
the COLD data (``$TOPO_SPN_COLD_DIR``, default ``../shared/data/cold``) a synthetic floor
padded to the COLD size is used.

With ``--classifier`` the timing also scores, after each update, the places it touched with
a place classifier (trained here on synthetic floors), as ``topo_mapper`` does with
``classifier_model_path``, and then every place once, as after a new grid.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from topo_spn.data.grid import UNKNOWN, OccupancyGrid
from topo_spn.data.sequence import Sequence
from topo_spn.graph.categories import RAW_LABELS
from topo_spn.mapping import MapperConfig, TopologicalMapper
from topo_spn.mapping.map_quality import map_sequence, robot_path
from topo_spn.mapping.thinning import thin_path

REPO = Path(__file__).resolve().parents[1]
COLD_DIR = Path(os.environ.get("TOPO_SPN_COLD_DIR", REPO.parent / "shared" / "data" / "cold"))
TIMING_SEQUENCE = "Freiburg/seq2_cloudy1"  # a 4992 x 4992 grid
FLOOR_SEQUENCES = (  # one per ground-truth floor (floor6 twice: its two sets of sequences)
    "Stockholm/floor4_cloudy_a1", "Stockholm/floor5_cloudy_a1", "Stockholm/floor6_cloudy_a1",
    "Stockholm/floor6_base_cloudy_a1", "Stockholm/floor7_cloudy_a1",
    "Freiburg/seq1_cloudy1", "Freiburg/seq2_cloudy1", "Freiburg/seq3_cloudy1",
)
COLD_CELLS = 4992


def _have_cold() -> bool:
    return (COLD_DIR / "topomaps").is_dir()


def _timing_input() -> tuple[str, OccupancyGrid, np.ndarray]:
    """(what, grid, whole tour [T, 2]) for the timing runs."""
    if _have_cold():
        from topo_spn.data.cold import load_cold_sequence

        seq = load_cold_sequence(COLD_DIR / "topomaps" / TIMING_SEQUENCE)
        return seq.name, seq.grid, robot_path(seq.grid, seq.poses[:, 1:3], 0.5)
    from topo_spn.data.synth import generate_floor

    seq = generate_floor(0)
    data = np.full((COLD_CELLS, COLD_CELLS), UNKNOWN, dtype=np.int8)
    data[: seq.grid.height, : seq.grid.width] = seq.grid.data
    grid = OccupancyGrid(data, seq.grid.resolution, seq.grid.origin_x, seq.grid.origin_y)
    return f"{seq.name} (synthetic, padded to {COLD_CELLS}^2)", grid, thin_path(seq.poses[:, 1:3], 0.5)


def _tiled(grid: OccupancyGrid, rows: int, cols: int) -> OccupancyGrid:
    """The grid repeated rows x cols times, the original tile at the origin."""
    return OccupancyGrid(np.tile(grid.data, (rows, cols)), grid.resolution, grid.origin_x, grid.origin_y)


def _time_tour(grid: OccupancyGrid, tour: np.ndarray, config: MapperConfig) -> tuple[np.ndarray, list[int]]:
    """Milliseconds per update, and the map's size after each."""
    mapper = TopologicalMapper(RAW_LABELS, config)
    times, sizes = [], []
    for position in tour:
        start = time.perf_counter()
        mapper.update(grid, position)
        times.append(time.perf_counter() - start)
        sizes.append(len(mapper.topo_map))
    return 1000.0 * np.array(times), sizes


def bench_timing(config: MapperConfig, poses: int = 100) -> None:
    what, grid, whole = _timing_input()
    tour = whole[:poses]
    print(f"time per update, {len(tour)} poses of {what}; window {config.window_size} m, "
          f"analysis cell {config.cell_size} m, {config.gibbs_sweeps} Gibbs sweeps (load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print(f"{'grid':>14} {'cells':>12} {'median ms':>10} {'p90 ms':>8} {'max ms':>8} {'first ms':>9}")
    for label, rows, cols in (("1x", 1, 1), ("2x (tiled)", 1, 2), ("4x (tiled)", 2, 2)):
        g = grid if rows == cols == 1 else _tiled(grid, rows, cols)
        ms, _ = _time_tour(g, tour, config)
        print(f"{label:>14} {g.width:>5} x {g.height:<5} {np.median(ms):>10.1f} {np.percentile(ms, 90):>8.1f} "
              f"{ms.max():>8.1f} {ms[0]:>9.1f}")
        del g
    ms, sizes = _time_tour(grid, whole, config)
    print(f"and along the whole tour ({len(whole)} poses), as the map grows:")
    for part in np.array_split(np.arange(len(whole)), 3):
        print(f"  updates {part[0] + 1:>4}-{part[-1] + 1:<4} map {sizes[part[0]]:>4}-{sizes[part[-1]]:<4} places: "
              f"median {np.median(ms[part]):.1f} ms, p90 {np.percentile(ms[part], 90):.1f} ms")


def bench_classifier(config: MapperConfig, poses: int = 150) -> None:
    from topo_spn.classifier import ClassifierConfig, PlaceClassifier, place_samples
    from topo_spn.data.synth import generate_floors
    from topo_spn.graph.categories import load_category_set
    from topo_spn.mapping.classifier_evidence import ClassifierEvidence

    what, grid, whole = _timing_input()
    classifier = PlaceClassifier.train(place_samples(generate_floors(4, seed=1), load_category_set("thesis4")), ClassifierConfig())
    mapper = TopologicalMapper(("DW", "CR", "1PO", "2PO"), config)
    evidence = ClassifierEvidence.for_categories(classifier, mapper.topo_map.categories)
    update_ms, scoring_ms = [], []
    for i, position in enumerate(whole[:poses]):
        start = time.perf_counter()
        update = mapper.update(grid if i == 0 else None, position)
        mid = time.perf_counter()
        touched = [p.id for p in (*update.added_places, *update.changed_places) if p.id in mapper.topo_map]
        evidence.label(mapper.topo_map, mapper.grid, touched)
        if i:
            update_ms.append((mid - start) * 1e3)
            scoring_ms.append((time.perf_counter() - mid) * 1e3)
    start = time.perf_counter()
    evidence.label(mapper.topo_map, mapper.grid, list(mapper.topo_map.places))
    every_ms = (time.perf_counter() - start) * 1e3
    print(f"{what}, {len(update_ms) + 1} poses: update median {np.median(update_ms):.1f} ms (p90 {np.percentile(update_ms, 90):.1f}); "
          f"classifier on the touched places median {np.median(scoring_ms):.1f} ms (p90 {np.percentile(scoring_ms, 90):.1f}, "
          f"max {max(scoring_ms):.1f}); all {len(mapper.topo_map)} places once {every_ms:.0f} ms")


def bench_quality(config: MapperConfig, every: bool) -> None:
    from topo_spn.data.cold import find_cold_sequences, load_cold_sequence

    if not _have_cold():
        sys.exit(f"no COLD data at {COLD_DIR}")
    if every:
        files = find_cold_sequences(COLD_DIR)
    else:
        files = [f for f in find_cold_sequences(COLD_DIR) if f.name in FLOOR_SEQUENCES]
    grids: dict = {}
    print(f"{'sequence':<32} {'places':>6} {'ph':>4} {'edges':>5} {'comp':>4} {'NN m':>5} {'COLD NN':>7} "
          f"{'cross':>5} {'cover %':>7} {'cat TV':>6} {'ms med':>6}  category % (ours / COLD)")
    reports = []
    for f in files:
        seq: Sequence = load_cold_sequence(f, grids)
        r = map_sequence(seq, TopologicalMapper(RAW_LABELS, config))
        reports.append(r)
        cats = sorted(set(r.proportions) | set(r.reference_proportions),
                      key=lambda c: -r.reference_proportions.get(c, 0))
        shares = " ".join(f"{c} {100 * r.proportions.get(c, 0):.0f}/{100 * r.reference_proportions.get(c, 0):.0f}"
                          for c in cats)
        print(f"{r.name:<32} {r.places:>6} {r.placeholders:>4} {r.edges:>5} {r.components:>4} {r.median_nn:>5.2f} "
              f"{r.reference_median_nn:>7.2f} {r.crossing_edges:>5} {100 * r.coverage:>7.1f} {r.category_tv:>6.3f} "
              f"{np.median(r.update_ms):>6.1f}  {shares}", flush=True)
    nn = np.array([r.median_nn for r in reports])
    print(f"{len(reports)} sequences: median NN {np.median(nn):.2f} m (range {nn.min():.2f}-{nn.max():.2f}); "
          f"edges crossing occupied cells {sum(r.crossing_edges for r in reports)}; "
          f"coverage min {100 * min(r.coverage for r in reports):.1f} %; "
          f"category TV mean {np.mean([r.category_tv for r in reports]):.3f}; "
          f"single component {sum(r.components == 1 for r in reports)}/{len(reports)}")


def draw_figure(config: MapperConfig, out: Path) -> None:
    from topo_spn.data.cold import load_cold_sequence
    from topo_spn.viz.mapped_floor import draw_mapped_floor

    seq = load_cold_sequence(COLD_DIR / "topomaps" / "Stockholm/floor4_cloudy_a1")
    mapper = TopologicalMapper(RAW_LABELS, config)
    r = map_sequence(seq, mapper)
    title = (f"{seq.name}: {r.places} places ({r.placeholders} placeholders), {r.edges} edges\n"
             f"median NN {r.median_nn:.2f} m, coverage {100 * r.coverage:.1f} %, "
             f"{r.crossing_edges} edges through occupied cells")
    draw_mapped_floor(seq.grid, mapper.topo_map, out, path=seq.poses[:, 1:3], title=title)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quality", action="store_true", help="per-floor checks on the COLD floors")
    parser.add_argument("--all", action="store_true", help="with --quality: every COLD sequence")
    parser.add_argument("--figure", type=Path, help="write a PNG of a mapped COLD floor")
    parser.add_argument("--classifier", action="store_true", help="time place-classifier evidence per update")
    args = parser.parse_args()
    config = MapperConfig()
    if args.classifier:
        bench_classifier(config)
    elif args.figure:
        draw_figure(config, args.figure)
    elif args.quality:
        bench_quality(config, args.all)
    else:
        bench_timing(config)


if __name__ == "__main__":
    main()
