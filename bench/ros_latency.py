"""Publish -> receipt latency of SemanticMap across processes (issue 8).

Starts ``spn_inference`` in its own process with a template model trained here on
synthetic floors, publishes TopologicalMaps of ~150, ~1,000 and ~10,000 places from this process
and measures the time from publishing a map to receiving its SemanticMap (matched by
revision). Two paths per size: the same map republished under new revisions (structure
cached), and a growing map, each publication 1-3 places larger than the last (what a
robot's mapper sends; ``topo_spn.data.growing``), a fifth of its places unvisited. Maps
go out one at a time, each once the previous one is answered and at least ``--period``
after it (default 0.1 s: a mapper maps every 0.5 m, 1-2 Hz), so the node's upkeep after an
answer is done before the next map, as on a robot; ``--period 0`` sends them back to back.
Prints median / p90 / min per size and path. Run: ``.venv/bin/python bench/ros_latency.py``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time

import numpy as np
import rclpy
from inference_process import BenchClient, bench_client, latency_summary, start_node, stop_node, train_model

from topo_spn.data.growing import growing_revisions
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.topo_map import TopoMap, disjoint_union
from topo_spn.ros.conversions import topo_map_to_msg


def _maps() -> tuple[list[TopoMap], dict[str, TopoMap]]:
    category_set = load_category_set("thesis4")
    floors = [category_set.apply(f.topo_map) for f in generate_floors(9, seed=11)]
    building = disjoint_union([floors[1 + i % 8] for i in range(80)])  # a multi-floor building's worth
    return floors[:2], {"~150": disjoint_union(floors[7:9]), "~1000": disjoint_union(floors[1:8]), "~10000": building}


_revisions = itertools.count(1)


def _growing(topo_map: TopoMap, runs: int) -> list[TopoMap]:
    """The last ``runs`` revisions of ``topo_map`` growing by 1-3 places, places whose id
    hashes below 0.2 unvisited (no category, the same in every revision)."""
    revisions = list(growing_revisions(topo_map, np.random.default_rng(3), first=len(topo_map) - 2 * runs))[-runs:]
    for revision in revisions:
        for place_id in list(revision.places):
            if (place_id * 2654435761 % 2**32) / 2**32 < 0.2:
                revision.set_category(place_id, None)
    return revisions


def _measure(client: BenchClient, maps: list[TopoMap], period: float) -> list[float]:
    """Latencies (ms) of publishing ``maps`` in turn, each under a new revision, once the
    previous one is answered and at least ``period`` seconds after it was published."""
    latencies = []
    sent = -math.inf
    for topo_map in maps:
        topo_map.revision = next(_revisions)
        msg = topo_map_to_msg(topo_map, client.node.get_clock().now().to_msg())
        while time.perf_counter() < sent + period:
            rclpy.spin_once(client.node, timeout_sec=0.001)
        sent = time.perf_counter()
        client.publisher.publish(msg)
        deadline = sent + 30
        while msg.revision not in client.replies and time.perf_counter() < deadline:
            rclpy.spin_once(client.node, timeout_sec=0.001)
        if msg.revision in client.replies:
            latencies.append((client.replies[msg.revision] - sent) * 1e3)
    return latencies


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--partitions", type=int, default=40)
    parser.add_argument("--sizes", nargs="+", default=["~150", "~1000", "~10000"], help="which map sizes to run")
    parser.add_argument(
        "--period", type=float, default=0.1,
        help="seconds from one publication to the next at least (a mapper maps every 0.5 m: 1-2 Hz; 0: back to back)",
    )
    args = parser.parse_args()
    train, sized = _maps()
    sized = {label: topo_map for label, topo_map in sized.items() if label in args.sizes}
    node_process = start_node(train_model(train), args.partitions)
    try:
        with bench_client("ros_latency_bench") as client:
            client.wait_for_node()
            print(
                f"spn_inference with K={args.partitions}; {args.runs} maps per size, one at least every {args.period:g} s;"
                " latency publish -> SemanticMap received"
            )
            for label, topo_map in sized.items():
                growing = _growing(topo_map, args.runs + 3)
                for path, maps in (("same map", [topo_map] * (args.runs + 3)), ("growing", growing)):
                    values = sorted(_measure(client, maps, args.period)[3:])  # 3 to warm up
                    if not values:
                        print(f"{label:>6} places ({len(topo_map)}), {path}: no replies")
                        continue
                    print(f"{label:>6} places ({len(topo_map):5d}), {path:8s}: {latency_summary(values)}")
    finally:
        stop_node(node_process)
    return 0


if __name__ == "__main__":
    sys.exit(main())
