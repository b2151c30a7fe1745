"""Memory and time of partitioning and inference on star-shaped maps vs normal maps (issue #15).

    OMP_NUM_THREADS=1 .venv/bin/python bench/star_map.py [--sizes 500 1000 2000 5000] [--model M.tspn]
        [--max-gb 16] [--repeats 3]

A *star* of N places is one hub joined to every other place (N - 1 edges): the hostile map
of issue #15, a 24 KB message at N = 2,000. For each star, and for two normal maps (the
largest of 12 synthetic floors and a synthetic building of ~1,000 places stitched from
them, as in ``bench/instance_spn.py``), it prints:

* the place graph's arrays (``PlaceGraph``: neighbour table and any overflow), in bytes;
* ``partition_graph`` with the model's K (40) partitions: median time, and the peak of the
  numpy memory it allocates (tracemalloc, in one more run that is not timed; numpy
  reports its buffers to it);
* ``TemplateModel.infer`` (partitioning, instance SPN, map-wide beliefs, MPE, novelty) with
  its structure not cached: median time and the peak RSS it adds to the process.

Each measurement runs in a forked child process (so one case's peak does not hide the
next one's), with its data segment limited to ``--max-gb`` (default: three quarters of
the memory available): a case that needs more reports ``MemoryError`` instead of taking
the machine down. Torch runs on one thread. The template model is trained here on the
synthetic floors (a few seconds) unless ``--model`` names one.
"""

from __future__ import annotations

import argparse
import multiprocessing
import resource
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from instance_spn import realistic_evidence, stitched  # noqa: E402  (bench/ is not a package)

from topo_spn.data.synth import generate_floors  # noqa: E402
from topo_spn.graph.categories import load_category_set  # noqa: E402
from topo_spn.graph.partition import partition_graph  # noqa: E402
from topo_spn.graph.templates import template_list  # noqa: E402
from topo_spn.graph.topo_map import Place, TopoMap  # noqa: E402
from topo_spn.models.template.config import TemplateConfig  # noqa: E402
from topo_spn.models.template.data import place_graph  # noqa: E402
from topo_spn.models.template.model import TemplateModel  # noqa: E402

SIZES = (500, 1_000, 2_000, 5_000)


def star_map(num_places: int, categories: tuple[str, ...], rng: np.random.Generator) -> TopoMap:
    """Place 0 (the hub, at the origin) joined to places 1..N-1 on a circle; random categories."""
    topo_map = TopoMap(categories)
    angles = np.linspace(0.0, 2 * np.pi, max(num_places - 1, 1), endpoint=False)
    topo_map.add_place(Place(0, 0.0, 0.0, False, categories[0]))
    for i, angle in enumerate(angles[: num_places - 1], start=1):
        topo_map.add_place(Place(i, 10.0 * np.cos(angle), 10.0 * np.sin(angle), False, str(rng.choice(categories))))
        topo_map.add_edge(0, i, 1.0)
    return topo_map


def graph_bytes(graph: object) -> int:
    """Bytes of the arrays a PlaceGraph holds (``nbytes``; before it had one: its neighbour table)."""
    nbytes = getattr(graph, "nbytes", None)
    return int(nbytes) if nbytes is not None else int(graph.neighbors.nbytes)


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize()


def _child(conn, fn: Callable[[], dict], max_bytes: int) -> None:
    try:
        resource.setrlimit(resource.RLIMIT_DATA, (max_bytes, max_bytes))
        conn.send(fn())
    except MemoryError:
        conn.send({"error": "MemoryError"})
    except Exception as error:  # report, do not hang the parent
        conn.send({"error": f"{type(error).__name__}: {error}"})
    finally:
        conn.close()


def in_child(fn: Callable[[], dict], max_bytes: int) -> dict:
    """Run ``fn`` in a forked process; its result dict, or {"error": ...} (also if it was killed)."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    process = ctx.Process(target=_child, args=(child, fn, max_bytes))
    process.start()
    child.close()
    try:
        result = parent.recv()
    except EOFError:
        result = {"error": "killed"}
    process.join()
    return result


def measure_partition(topo_map: TopoMap, model: TemplateModel, repeats: int) -> dict:
    graph = place_graph(topo_map)
    templates = template_list(model.config.templates)
    k = model.config.partitions
    attempts = max(model.config.attempts or k, k)
    tracemalloc.start()  # one traced run for the peak (tracing slows allocation: not timed)
    partition_graph(graph, templates, k, np.random.default_rng(0), attempts).check_exact_cover()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        partition_graph(graph, templates, k, np.random.default_rng(r), attempts)
        times.append(time.perf_counter() - start)
    degree = np.bincount(graph.edges.ravel(), minlength=max(graph.num_places, 1))
    return {"table": graph_bytes(graph), "max_degree": int(degree.max()), "time": statistics.median(times), "peak": peak}


def measure_infer(topo_map: TopoMap, model: TemplateModel, repeats: int) -> dict:
    torch.set_num_threads(1)
    lam = realistic_evidence(topo_map, model.categories, np.random.default_rng(1))
    before = rss_bytes()
    times = []
    for r in range(repeats):
        model.clear_cache()
        start = time.perf_counter()
        model.infer(topo_map, evidence=lam, seed=r)
        times.append(time.perf_counter() - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"time": statistics.median(times), "rss": max(peak - before, 0)}


def mb(value: float) -> str:
    return f"{value / 2**20:>9.1f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="star sizes (places)")
    parser.add_argument("--model", type=Path, help="a trained template model (default: train one here)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per case (median)")
    with open("/proc/meminfo") as meminfo:
        available = next((int(line.split()[1]) * 1024 for line in meminfo if line.startswith("MemAvailable")), 8 * 2**30)
    parser.add_argument("--max-gb", type=float, default=0.75 * available / 2**30, help="memory limit of each case")
    args = parser.parse_args()
    torch.set_num_threads(1)
    max_bytes = int(args.max_gb * 2**30)
    category_set = load_category_set("thesis4")
    floors = [category_set.apply(seq.topo_map) for seq in generate_floors(12, seed=7)]
    if args.model is not None:
        model = TemplateModel.load(args.model)
    else:
        start = time.perf_counter()
        model = TemplateModel.train(floors, TemplateConfig(), category_set="thesis4", progress=False)
        print(f"trained the default template model on {len(floors)} synthetic floors in {time.perf_counter() - start:.1f} s")
    k = model.config.partitions
    print(f"templates {', '.join(model.config.templates)}; K = {k}; torch threads 1; limit {args.max_gb:.1f} GiB per case")
    rng = np.random.default_rng(0)
    maps = [("synthetic floor", max(floors, key=len)), ("synthetic building ~1,000", stitched(floors, 1_000, rng))]
    maps += [(f"star {n:,}", star_map(n, model.categories, rng)) for n in args.sizes]
    header = (
        f"{'map':28s} {'places':>7s} {'max deg':>8s} {'graph MB':>9s} {'partition s':>12s} {'part. MB':>9s} "
        f"{'infer s':>9s} {'infer MB':>9s}"
    )
    print(header)
    print("-" * len(header))
    for name, topo_map in maps:
        part = in_child(lambda: measure_partition(topo_map, model, args.repeats), max_bytes)
        infer = in_child(lambda: measure_infer(topo_map, model, args.repeats), max_bytes)
        if "error" in part:
            cells = f"{'-':>8s} {'-':>9s} {part['error']:>22s}"
        else:
            cells = f"{part['max_degree']:>8d} {mb(part['table'])} {part['time']:>12.3f} {mb(part['peak'])}"
        cells += f" {infer['error']:>19s}" if "error" in infer else f" {infer['time']:>9.3f} {mb(infer['rss'])}"
        print(f"{name:28s} {len(topo_map):>7d} {cells}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
