"""Instance-SPN rebuild and all-marginals time vs map size and K (template method, thesis 4.3).

    .venv/bin/python bench/instance_spn.py [--cold ../shared/data/cold] [--model M.tspn] [--threads 1]

For each map (a COLD map, one synthetic floor, and synthetic buildings of ~1,000 and
~10,000 places stitched from floors) and each K in (5, 40, 100) it times, median over
repeats:

* rebuild: Algorithm-1 partitioning (K partitions) + the instance SPN's index tensors;
* marginals: one instance-SPN query (log-likelihood, all marginals mixed over partitions,
  per-place novelty), partitions cached (the *warm* path: what a map update whose structure
  did not change costs);
* beliefs cold / warm: the default map-wide beliefs (loopy BP over the K partitions'
  factors, ``TemplateModel.map_bp(...).beliefs``) with a fresh structure (partitioning and
  factor tensors included) and with the structure cached;
* infer cold / warm: ``TemplateModel.infer`` (query + MPE + novelty score) with a fresh
  structure (cold: partitions not cached) and with the same map again (warm: partitions
  cached and BP starting where it stopped, so it has nothing to update).

Three more tables (``--growing-only``: only these) time the path a robot's node takes: the
map grows by 1-3 places per update (``topo_spn.data.growing``, breadth-first from a random
place) and every revision is answered by ``infer`` with K = 40, partitioned incrementally from the previous one and
BP started from its messages; medians over 30 updates near each size, split by how many
places the update added, and the slowest tenth (p90), beside the incremental partitioning alone; once with observed
categories, once with every visited place's evidence soft (a place classifier's), and
once soft with ``beliefs="partitions"`` (the instance SPN's prior mix, no BP: what README
recommends for a classifier-fed robot). After
each answer the bench calls ``upkeep`` as the node does (a drifted map's fresh
partitioning, off the answer's path) and reports how many updates had some and its median;
the last column is the median ``infer`` over the same revisions with nobody calling it.

Evidence is realistic: every place's true category observed except a random 20 % (as a
robot's map with unvisited placeholders). Prints one table; GraphSPN (the thesis'
follow-up) needed about 1 s on a GPU for 150 places with K = 40, plus minutes to build.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from topo_spn.data.growing import growing_revisions
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.partition import partition_graph
from topo_spn.graph.partition_update import structure_change, update_partitions
from topo_spn.graph.templates import template_list
from topo_spn.graph.topo_map import Place, TopoMap
from topo_spn.models.map_evidence import label_evidence, labels
from topo_spn.models.template.config import Beliefs, TemplateConfig
from topo_spn.models.template.data import place_graph
from topo_spn.models.template.model import TemplateModel

KS = (5, 40, 100)
SIZES = (1_000, 10_000)


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def stitched(floors: list[TopoMap], target: int, rng: np.random.Generator) -> TopoMap:
    """One connected building of about ``target`` places: copies of ``floors`` side by side,
    each joined to the previous one by a corridor-to-corridor edge."""
    result = TopoMap(floors[0].categories)
    previous: list[int] = []
    copy = 0
    while len(result) < target:
        floor = floors[copy % len(floors)]
        offset = copy * 100_000
        for p in floor.places.values():
            result.add_place(Place(p.id + offset, p.x + 40.0 * copy, p.y, False, p.category))
        for a, b, cost in floor.edges():
            result.add_edge(a + offset, b + offset, cost)
        corridor = [p.id + offset for p in floor.places.values() if p.category == "CR"] or [next(iter(floor.places)) + offset]
        if previous:
            result.add_edge(int(rng.choice(previous)), int(rng.choice(corridor)), 1.0)
        previous = corridor
        copy += 1
    return result


def realistic_evidence(topo_map: TopoMap, categories: tuple[str, ...], rng: np.random.Generator) -> np.ndarray:
    truth = labels(topo_map, categories)
    lam = label_evidence(truth, len(categories))
    lam[rng.random(truth.size) < 0.2] = 1.0
    return lam


def stable_evidence(topo_map: TopoMap, categories: tuple[str, ...]) -> np.ndarray:
    """As :func:`realistic_evidence`, but the unknown 20 % chosen by place id, so that a
    place keeps its evidence from one revision of a growing map to the next."""
    lam = label_evidence(labels(topo_map, categories), len(categories))
    lam[(topo_map.arrays().ids * 2654435761 % 2**32) / 2**32 < 0.2] = 1.0
    return lam


def stable_soft_evidence(topo_map: TopoMap, categories: tuple[str, ...]) -> np.ndarray:
    """As :func:`stable_evidence`, but every visited place's row soft, as a place
    classifier's likelihoods are (scaled to max 1, the true category highest, the others
    between 0.05 and 0.5, fixed per place id): no evidence pattern repeats."""
    lam = stable_evidence(topo_map, categories)
    ids = topo_map.arrays().ids[:, None]
    noise = ((ids * 2654435761 + np.arange(len(categories))[None] * 40503) % 2**32) / 2**32
    visited = ~np.all(lam == 1.0, axis=1)
    lam[visited] = np.maximum(lam[visited], 0.05 + 0.45 * noise[visited])
    return lam


GROWING_CASES: tuple[tuple[str, Callable[[TopoMap, tuple[str, ...]], np.ndarray], Beliefs], ...] = (
    ("observed categories", stable_evidence, "map"),
    ("classifier-like soft evidence", stable_soft_evidence, "map"),
    # what README recommends for a robot whose evidence is a place classifier's: no BP at all
    ("classifier-like soft evidence, beliefs: partitions (prior mix)", stable_soft_evidence, "partitions"),
)


def growing_table(model: TemplateModel, maps: list[tuple[str, TopoMap]], updates: int = 30) -> None:
    for label, evidence, beliefs in GROWING_CASES:
        _growing_rows(model, maps, updates, label, evidence, beliefs)


def _growing_rows(
    model: TemplateModel,
    maps: list[tuple[str, TopoMap]],
    updates: int,
    label: str,
    evidence: Callable[[TopoMap, tuple[str, ...]], np.ndarray],
    beliefs: Beliefs,
) -> None:
    print(f"\ngrowing map, K = {model.config.partitions}, {label}: infer per update (1-3 places added), median ms;")
    print("p90: the slowest tenth; upkeep after each answer (as the node does it): how many updates had some, its median ms;")
    print("no upkeep: the median when nobody calls it")
    print(f"{'map':30s} {'places':>7s} {'+1 place':>9s} {'+2':>7s} {'+3':>7s} {'all':>7s} {'p90':>6s} {'partitions':>11s} {'upkeeps':>8s} {'ms':>6s} {'no upkeep':>10s}")
    for name, topo_map in maps:
        revisions = list(growing_revisions(topo_map, np.random.default_rng(3), first=len(topo_map) - 2 * updates))
        model.clear_cache()
        by_added: dict[int, list[float]] = {1: [], 2: [], 3: []}
        partition_times = []
        templates = template_list(model.config.templates)
        parts = None
        upkeeps = []
        for i, revision in enumerate(revisions[: updates + 4]):
            lam = evidence(revision, model.categories)
            start = time.perf_counter()
            model.infer(revision, evidence=lam, beliefs=beliefs)
            elapsed = (time.perf_counter() - start) * 1e3
            start = time.perf_counter()
            if model.upkeep() and i >= 3:
                upkeeps.append((time.perf_counter() - start) * 1e3)
            arrays, graph = revision.arrays(), place_graph(revision)
            start = time.perf_counter()
            if parts is None:
                parts = partition_graph(graph, templates, model.config.partitions, np.random.default_rng(0))
            else:
                change = structure_change(previous.ids, previous.edges, arrays.ids, arrays.edges)
                parts = update_partitions(parts, change.new_of_old, change.changed, graph, templates, np.random.default_rng(i)).partitions
            partitioning = (time.perf_counter() - start) * 1e3
            previous = arrays
            if i >= 3:  # the first revisions are partitioned from scratch
                by_added.setdefault(len(revision) - len(revisions[i - 1]), []).append(elapsed)
                partition_times.append(partitioning)
        cells = [f"{statistics.median(by_added[a]):>7.1f}" if by_added.get(a) else f"{'-':>7s}" for a in (1, 2, 3)]
        every = [t for times in by_added.values() for t in times]
        upkeep = f"{statistics.median(upkeeps):>6.1f}" if upkeeps else f"{'-':>6s}"
        without = _median_without_upkeep(model, revisions[: updates + 4], evidence, beliefs)
        print(
            f"{name:30s} {len(topo_map):>7d}   {cells[0]} {cells[1]} {cells[2]} {statistics.median(every):>7.1f} {np.percentile(every, 90):>6.1f}"
            f" {statistics.median(partition_times):>11.1f} {len(upkeeps):>8d} {upkeep} {without:>10.1f}"
        )
        model.clear_cache()


def _median_without_upkeep(
    model: TemplateModel, revisions: list[TopoMap], evidence: Callable[[TopoMap, tuple[str, ...]], np.ndarray], beliefs: Beliefs
) -> float:
    """Median ms of ``infer`` over the same revisions when nothing calls ``upkeep`` (each
    drifted revision's successor then partitions afresh itself, with the same answers)."""
    model.clear_cache()
    times = []
    for i, revision in enumerate(revisions):
        lam = evidence(revision, model.categories)
        start = time.perf_counter()
        model.infer(revision, evidence=lam, beliefs=beliefs)
        if i >= 3:
            times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cold", type=Path, default=Path(os.environ.get("TOPO_SPN_COLD_DIR", "../shared/data/cold")))
    parser.add_argument("--model", type=Path, help="a trained template model (default: train one here)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--growing-only", action="store_true", help="only the growing-map tables")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    category_set = load_category_set("thesis4")
    floors = [category_set.apply(seq.topo_map) for seq in generate_floors(12, seed=7)]
    maps: list[tuple[str, TopoMap]] = []
    if (args.cold / "topomaps").is_dir():
        from topo_spn.data.cold import find_cold_sequences, load_cold_topo_map

        cold = [category_set.apply(load_cold_topo_map(f)) for f in find_cold_sequences(args.cold, "Stockholm")]
        maps.append(("COLD (largest Stockholm map)", max(cold, key=len)))
        training = cold
    else:
        print(f"(no COLD data at {args.cold}: synthetic maps only)", file=sys.stderr)
        training = floors
    maps.append(("synthetic floor", max(floors, key=len)))
    maps += [(f"synthetic building ~{n:,}", stitched(floors, n, rng)) for n in SIZES]
    if args.model is not None:
        model = TemplateModel.load(args.model)
    else:
        start = time.perf_counter()
        model = TemplateModel.train(training, TemplateConfig(), category_set="thesis4", progress=False)
        print(f"trained the default template model on {len(training)} maps in {time.perf_counter() - start:.1f} s")
    print(f"templates {', '.join(model.config.templates)}; torch threads {torch.get_num_threads()}")
    header = (
        f"{'map':30s} {'places':>7s} {'K':>4s} {'rebuild':>9s} {'marginals':>10s} {'beliefs cold':>13s} "
        f"{'beliefs warm':>13s} {'BP iter':>8s} {'infer cold':>11s} {'infer warm':>11s} {'us/place':>9s}"
    )
    if args.growing_only:
        growing_table(model, maps)
        return 0
    print(header)
    print("-" * len(header))
    for name, topo_map in maps:
        n = len(topo_map)
        repeats = 21 if n < 500 else (7 if n < 5_000 else 3)
        lam = realistic_evidence(topo_map, model.categories, rng)
        lam_t = torch.from_numpy(lam).to(torch.float32)[None]
        for k in KS:
            seeds = iter(range(10**6))
            rebuild = median_ms(lambda: model.instance(topo_map, k, seed=None), repeats)
            spn = model.instance(topo_map, k)
            marginals = median_ms(lambda: spn.query(lam_t, model.config.mixing), repeats)
            beliefs_cold = median_ms(lambda: model.map_bp(topo_map, k, seed=2000 + next(seeds)).beliefs(lam_t), repeats)
            bp = model.map_bp(topo_map, k)
            beliefs_warm = median_ms(lambda: bp.beliefs(lam_t), repeats)
            iterations = bp.beliefs(lam_t).iterations
            cold = median_ms(lambda: model.infer(topo_map, evidence=lam, partitions=k, seed=1000 + next(seeds)), repeats)
            model.infer(topo_map, evidence=lam, partitions=k)
            warm = median_ms(lambda: model.infer(topo_map, evidence=lam, partitions=k), repeats)
            print(
                f"{name:30s} {n:>7d} {k:>4d} {rebuild:>7.1f}ms {marginals:>8.1f}ms {beliefs_cold:>11.1f}ms "
                f"{beliefs_warm:>11.1f}ms {iterations:>8d} {cold:>9.1f}ms {warm:>9.1f}ms {1e3 * cold / n:>9.1f}"
            )
            model.clear_cache()  # keep memory flat across the big maps
    growing_table(model, maps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
