"""Publish -> SemanticMap latency of two robots' spn_inference nodes on one DDS network.

Two ``spn_inference`` processes, under ``/robot1`` and ``/robot2``, on one domain, with one
template model trained here. Each robot gets its own floor's map, growing by 1-3 places per
publication (as its mapper would send it). First each robot alone (the other idle), then
both at once: every step publishes both robots' next maps together, so the two inferences
compete for the CPU. Prints median / p90 per robot and mode (benches print, tests never
assert timings). Run: ``.venv/bin/python bench/multi_robot.py``.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import rclpy
from inference_process import BenchClient, attach_client, bench_client, latency_summary, start_node, stop_node, train_model

from topo_spn.data.growing import growing_revisions
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.topo_map import TopoMap, disjoint_union
from topo_spn.ros.conversions import topo_map_to_msg

NAMESPACES = ("/robot1", "/robot2")


def _floors() -> tuple[list[TopoMap], dict[str, TopoMap]]:
    """Training maps, and each robot's floor (different buildings, different sizes)."""
    category_set = load_category_set("thesis4")
    maps = [category_set.apply(f.topo_map) for f in generate_floors(7, seed=11)]
    return maps[:2], {"/robot1": disjoint_union(maps[2:5]), "/robot2": disjoint_union(maps[5:7])}


def _growing(topo_map: TopoMap, runs: int, seed: int) -> list[TopoMap]:
    """The last ``runs`` revisions of ``topo_map`` growing by 1-3 places (starting 3 places
    per run short of the whole map leaves at least ``runs`` revisions)."""
    return list(growing_revisions(topo_map, np.random.default_rng(seed), first=len(topo_map) - 3 * runs))[-runs:]


def _publish_together(clients: dict[str, BenchClient], maps: dict[str, TopoMap], revision: int) -> dict[str, float]:
    """Publish each client's map under ``revision`` at once; latency (ms) of each reply."""
    sent = {}
    for namespace, client in clients.items():
        msg = topo_map_to_msg(maps[namespace], client.node.get_clock().now().to_msg())
        msg.revision = revision
        sent[namespace] = time.perf_counter()
        client.publisher.publish(msg)
    node = next(iter(clients.values())).node  # all clients share one node
    deadline = time.perf_counter() + 30
    while not all(revision in c.replies for c in clients.values()) and time.perf_counter() < deadline:
        rclpy.spin_once(node, timeout_sec=0.001)
    return {ns: (c.replies[revision] - sent[ns]) * 1e3 for ns, c in clients.items() if revision in c.replies}


def _report(mode: str, latencies: dict[str, list[float]], sizes: dict[str, str]) -> None:
    for namespace, values in latencies.items():
        values = sorted(values[3:])  # 3 to warm up
        if not values:
            print(f"{mode:>5} {namespace}: no replies")
            continue
        print(f"{mode:>5} {namespace} ({sizes[namespace]} places): {latency_summary(values)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--partitions", type=int, default=40)
    args = parser.parse_args()
    train, floors = _floors()
    steps = args.runs + 3
    # alone and both get different revisions: a map seen before would be answered from cache
    grown = {ns: _growing(floors[ns], 2 * steps, seed) for seed, ns in enumerate(NAMESPACES)}
    sizes = {ns: f"{len(grown[ns][0])}-{len(grown[ns][-1])}" for ns in NAMESPACES}
    model_path = train_model(train)
    processes = [start_node(model_path, args.partitions, ns) for ns in NAMESPACES]
    try:
        with bench_client("multi_robot_bench", NAMESPACES[0]) as first:
            clients = {NAMESPACES[0]: first, NAMESPACES[1]: attach_client(first.node, NAMESPACES[1])}
            for client in clients.values():
                client.wait_for_node()
            print(f"two spn_inference processes, K={args.partitions}; latency publish -> SemanticMap received")
            revision = 0
            for namespace in NAMESPACES:
                alone = {namespace: []}
                for step in range(steps):
                    revision += 1
                    reply = _publish_together({namespace: clients[namespace]}, {namespace: grown[namespace][step]}, revision)
                    alone[namespace] += reply.values()
                _report("alone", alone, sizes)
            both = {ns: [] for ns in NAMESPACES}
            for step in range(steps, 2 * steps):
                revision += 1
                for ns, latency in _publish_together(clients, {ns: grown[ns][step] for ns in NAMESPACES}, revision).items():
                    both[ns].append(latency)
            _report("both", both, sizes)
    finally:
        for process in processes:
            stop_node(process)
    return 0


if __name__ == "__main__":
    sys.exit(main())
