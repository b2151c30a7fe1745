"""Load on ``spn_inference`` across processes, and its restart time (issue 15).

A ~1,000-place map is published at 10 Hz for ``--seconds`` in two ways: the same structure
with a few places' categories changing every time (a robot labelling places as it visits
them), and the structure changing too (the map growing by 1-3 places per publication). For
each: the share of publications answered (the node coalesces bursts, so an answer always
concerns the newest map it saw), latency publish -> SemanticMap for the answered ones
(median / p90) and the node's resident memory at the start and the end. Then the node is
killed (SIGKILL) and restarted while the map stays latched: time from the new process's
start to its first SemanticMap, median over ``--restarts``, beside the time this Python
takes to import torch alone (the floor of any restart) and what the rest is spent on.
Last, ``spn_inference --respawn``: its node process killed ``--restarts`` times, each
time the seconds from the kill to the respawned node's first answer.

The bench keeps DDS discovery on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
unless the environment says otherwise, and prints the range; the node's transport depends
on it (docs/design.md, "Restarts"), so run it with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
too. The parts of a fresh restart are medians of separate runs: their sum can exceed the
restart's own median.

    .venv/bin/python bench/ros_load.py [--seconds 20] [--restarts 5]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from inference_process import bench_client, start_node, stop_node, train_model

from topo_spn.data.growing import growing_revisions
from topo_spn.data.synth import generate_floors
from topo_spn.graph.categories import load_category_set
from topo_spn.graph.topo_map import TopoMap, disjoint_union
from topo_spn.ros.conversions import topo_map_to_msg
from topo_spn.ros.respawn import QUICK_DEATH_S, child_processes

RATE_HZ = 10.0


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def relabelled(topo_map: TopoMap, rng: np.random.Generator, count: int = 3) -> TopoMap:
    """A copy with ``count`` random places' categories cleared or set (structure unchanged)."""
    copy = topo_map.copy()
    for place_id in rng.choice(sorted(copy.places), size=count, replace=False):
        copy.set_category(int(place_id), None if copy.places[int(place_id)].category else "CR")
    return copy


def load(client, maps: list[TopoMap], pid: int, first_revision: int) -> str:
    sent: dict[int, float] = {}
    rss_start = rss_mb(pid)
    start = time.perf_counter()
    for i, topo_map in enumerate(maps):
        topo_map.revision = first_revision + i
        msg = topo_map_to_msg(topo_map, client.node.get_clock().now().to_msg())
        while time.perf_counter() < start + i / RATE_HZ:
            rclpy.spin_once(client.node, timeout_sec=0.001)
        sent[msg.revision] = time.perf_counter()
        client.publisher.publish(msg)
    deadline = time.perf_counter() + 5
    while time.perf_counter() < deadline and max(sent) not in client.replies:
        rclpy.spin_once(client.node, timeout_sec=0.01)
    latencies = sorted((client.replies[r] - t) * 1e3 for r, t in sent.items() if r in client.replies)
    p90 = latencies[int(0.9 * (len(latencies) - 1))] if latencies else float("nan")
    return (
        f"answered {len(latencies)} of {len(sent)} ({100 * len(latencies) / len(sent):.0f} %), "
        f"latency median {statistics.median(latencies):.1f} ms p90 {p90:.1f} ms, "
        f"RSS {rss_start:.0f} -> {rss_mb(pid):.0f} MB"
    )


def restart_times(client, model_path: Path, latched: TopoMap, restarts: int) -> list[float]:
    msg = topo_map_to_msg(latched)
    msg.revision = 10**9
    client.publisher.publish(msg)  # stays latched for every new subscriber
    times = []
    for _ in range(restarts):
        client.replies.clear()
        started = time.perf_counter()
        process = start_node(model_path, 40)
        _answered(client, msg.revision, 60)
        times.append(time.perf_counter() - started)
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    return times


def respawn_times(client, model_path: Path, latched: TopoMap, restarts: int) -> list[float]:
    """``spn_inference --respawn``: its node process killed (SIGKILL) ``restarts`` times;
    each time, the seconds from the kill to the first answer of the respawned node to the
    latched map (the node's parent has done the imports already). Each node runs past
    ``QUICK_DEATH_S`` before it is killed: the parent takes a node that dies sooner, over
    and over, for a crash loop and stops respawning it."""
    msg = topo_map_to_msg(latched)
    msg.revision = 10**9 + 1
    client.publisher.publish(msg)
    parent = start_node(model_path, 40, respawn=True)
    times = []
    try:
        _wait_for_reply(client, msg.revision, 60)
        for _ in range(restarts):
            time.sleep(QUICK_DEATH_S)
            (child,) = child_processes(parent.pid)
            client.replies.clear()
            killed = time.perf_counter()
            os.kill(child, signal.SIGKILL)
            _wait_for_reply(client, msg.revision, 60)
            times.append(time.perf_counter() - killed)
    finally:
        stop_node(parent)
    return times


def _wait_for_reply(client, revision: int, timeout_s: float) -> None:
    if not _answered(client, revision, timeout_s):
        raise RuntimeError(f"no answer to revision {revision} within {timeout_s:.0f} s")


def _answered(client, revision: int, timeout_s: float) -> bool:
    """Spin ``client`` until it has the answer to ``revision`` or ``timeout_s`` passed; whether it has."""
    deadline = time.perf_counter() + timeout_s
    while revision not in client.replies and time.perf_counter() < deadline:
        rclpy.spin_once(client.node, timeout_sec=0.005)
    return revision in client.replies


def startup_parts(model_path: Path, latched: TopoMap, repeats: int = 3) -> tuple[float, float, float]:
    """What a restart spends besides ROS, median seconds: a fresh interpreter importing the
    node's module (timed from outside, so interpreter start-up counts), loading the model
    file, and its first (cold) inference on the latched map."""
    from topo_spn.models.loading import load_model

    starts, loads, infers = [], [], []
    for _ in range(repeats):
        begin = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import topo_spn.ros.inference_node"], check=True)
        starts.append(time.perf_counter() - begin)
        begin = time.perf_counter()
        model = load_model(model_path, "template")
        loads.append(time.perf_counter() - begin)
        begin = time.perf_counter()
        model.infer(latched, partitions=40, seed=0)
        infers.append(time.perf_counter() - begin)
    return statistics.median(starts), statistics.median(loads), statistics.median(infers)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--restarts", type=int, default=5)
    args = parser.parse_args()
    category_set = load_category_set("thesis4")
    floors = [category_set.apply(f.topo_map) for f in generate_floors(11, seed=11)]
    big = disjoint_union(floors[2:11])
    rng = np.random.default_rng(0)
    count = int(args.seconds * RATE_HZ)
    model_path = train_model(floors[:2])
    node = start_node(model_path, 40)
    try:
        with bench_client("ros_load_bench") as client:
            client.wait_for_node()
            print(f"spn_inference, K = 40, {len(big)} places at {RATE_HZ:.0f} Hz for {args.seconds:.0f} s")
            print(f"  categories changing: {load(client, [relabelled(big, rng) for _ in range(count)], node.pid, 1)}")
            growing = list(growing_revisions(big, np.random.default_rng(1), first=len(big) - 2 * count))[-count:]
            print(f"  structure changing:  {load(client, growing, node.pid, 10**6)}")
            stop_node(node)
            times = restart_times(client, model_path, big, args.restarts)
            imports = [float(subprocess.run([sys.executable, "-c", "import time; t = time.perf_counter(); import torch; print(time.perf_counter() - t)"],
                                            capture_output=True, text=True, check=True).stdout) for _ in range(3)]
            print(f"  restart (SIGKILL, new process) to first answer from the latched map: median {statistics.median(times):.2f} s "
                  f"(each: {', '.join(f'{t:.2f}' for t in times)}); importing torch alone takes {statistics.median(imports):.2f} s")
            warm = respawn_times(client, model_path, big, args.restarts)
            print(f"  spn_inference --respawn, node process killed (SIGKILL) to the new one's first answer: median "
                  f"{statistics.median(warm):.2f} s (each: {', '.join(f'{t:.2f}' for t in warm)}); "
                  f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")
            start, loading, infer = startup_parts(model_path, big)
            rest = statistics.median(times) - start - loading - infer
            print(f"  of which: interpreter start and the node's imports {start:.2f} s, model load {loading:.2f} s, "
                  f"first inference {infer:.2f} s; rclpy, DDS discovery and delivery the remaining {rest:.2f} s")
    finally:
        if node.poll() is None:
            stop_node(node)
    return 0


if __name__ == "__main__":
    sys.exit(main())
