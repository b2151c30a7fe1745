"""``spn_inference``: the SPN inference node (a thin adapter around the models).

Subscribes to ``topo_map``; on every change it rebuilds the instance SPN of the loaded
model for the newest map and publishes the ``semantic_map`` (per place and placeholder:
category marginals, the category in the MPE completion, per-place novelty; the map's
log-likelihood and novelty score), the novelty alone as std_msgs/Float64 (``novelty``, for
plotting) and coloured RViz markers. Bursts are coalesced: a worker thread always takes the
newest map, so stale maps are skipped, never queued; with ``abandon_superseded`` (the
default) it also stops working on a map as soon as a newer one is waiting, so that a slow map
(a large one, or one partitioned afresh) does not delay the newest. It never abandons two
maps in a row: a robot that publishes faster than its map is answered still gets every other
answer. After publishing, the worker does the model's deferred work
(``upkeep``: a growing map whose repairs drifted is partitioned afresh for its next
revision), off the path from map to beliefs.

A model file that is missing or incompatible at start-up is reported once, clearly, and the
node keeps running without publishing beliefs (diagnostics say why) until ``model_path`` is
set to a good file at run time. At run time a new file is loaded and checked before the
working model is dropped: a refused one leaves it in place and the parameter change fails
with the reason. Malformed maps are rejected with a log line naming the problem.

A managed (lifecycle) node, as nav2 runs them: configuring loads the model and creates the
publishers, the subscription, the services and the worker; only while active are maps
processed and beliefs published (a map received while inactive is held, and answered on
activation). With ``autostart`` (the default) it configures and activates itself, so that
it runs as a plain node when nothing manages it. While configured it offers
``~/load_model`` (the same load-and-check as setting ``model_path``/``method``) and
``~/infer`` (beliefs of a given map, answered instead of published).
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.lifecycle import LifecyclePublisher
from rclpy.parameter import Parameter
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from std_msgs.msg import Float64
from topo_spn_msgs.msg import SemanticMap, TopologicalMap
from topo_spn_msgs.srv import Infer, LoadModel
from visualization_msgs.msg import MarkerArray

from topo_spn.graph.limits import DEFAULT_MAX_DEGREE, DEFAULT_MAX_PLACES, MapLimits
from topo_spn.graph.topo_map import TopoMap
from topo_spn.models.loading import METHODS, Beliefs, LoadedModel, ModelLoadError, load_model
from topo_spn.models.map_evidence import CategoryMismatchError
from topo_spn.models.registry import get_method, method_names
from topo_spn.models.superseded import StopCheck, Superseded
from topo_spn.ros.conversions import MessageError, msg_to_topo_map, semantic_map_msg
from topo_spn.ros.diagnostics import ERROR, OK, WARN, diagnostic_array
from topo_spn.ros.discovery import use_udp_transport
from topo_spn.ros.guard import answering, guarded
from topo_spn.ros.managed import AUTOSTART, ManagedNode
from topo_spn.ros.markers import map_markers
from topo_spn.ros.parameters import ParamSpec, declare
from topo_spn.ros.qos import LATCHED, STREAM
from topo_spn.ros.respawn import RESPAWN_FLAG, respawning, take_flag
from topo_spn.ros.spinning import spin_nodes

WORKER_JOIN_TIMEOUT_S = 10.0
"""How long cleanup waits for the worker to finish the map it is on (a large map's inference
takes seconds); a worker still busy then exits by itself once that map is done."""


def _parameter_specs() -> list[ParamSpec]:
    return [
        AUTOSTART,
        ParamSpec("model_path", "", "model file written by `topo-spn train` (empty: no beliefs until set)"),
        ParamSpec("method", "template", "inference method of the model file", choices=METHODS),
        ParamSpec("partitions", 40, "K: graph partitions of the instance SPN (template method)", min_value=1, max_value=1000),
        ParamSpec("seed", 0, "seed of the partitioning (same map, same beliefs)", min_value=0, max_value=2**31 - 1),
        ParamSpec("topo_map_topic", "topo_map", "topological map input (latched)", read_only=True),
        ParamSpec("semantic_map_topic", "semantic_map", "beliefs output (latched)", read_only=True),
        ParamSpec("novelty_topic", "novelty", "novelty score output (std_msgs/Float64)", read_only=True),
        ParamSpec("markers_topic", "semantic_map/markers", "RViz markers output", read_only=True),
        ParamSpec("publish_markers", True, "publish RViz markers coloured by the MPE completion"),
        ParamSpec("max_places", DEFAULT_MAX_PLACES, "maps with more places are refused (bounds memory and time)", min_value=1, max_value=10_000_000),
        ParamSpec("max_degree", DEFAULT_MAX_DEGREE, "maps with a place of more neighbours are refused (no building has such a hub)", min_value=1, max_value=100_000),
        ParamSpec("abandon_superseded", True, "stop inferring on a map once a newer one is waiting (never twice in a row)"),
        ParamSpec("torch_threads", 1, "torch intra-op threads (the template SPNs are small: 1 is fastest)", min_value=1, max_value=256, read_only=True),
        ParamSpec("diagnostics_period", 1.0, "seconds between /diagnostics messages", min_value=0.1, max_value=60.0, read_only=True),
    ]


class SpnInferenceNode(ManagedNode):
    """Beliefs of the newest topological map, published while active (see the module doc)."""

    semantic_pub: LifecyclePublisher
    novelty_pub: LifecyclePublisher
    marker_pub: LifecyclePublisher
    diagnostics_pub: LifecyclePublisher
    _subscription: Subscription
    _timer: Timer
    _servers: list[Service]

    def __init__(self) -> None:
        super().__init__("spn_inference")
        self.params = declare(self, _parameter_specs(), self._on_parameters)
        torch.set_num_threads(self.params["torch_threads"])
        self.model: LoadedModel | None = None
        self.model_status = "not configured"
        self._lock = threading.Condition()  # the hand-over of maps to the worker, and _active
        self._inference_lock = threading.Lock()  # the model's caches are not thread-safe: worker vs ~/infer
        self._latest: TopologicalMap | None = None  # newest map not yet processed
        self._last: TopologicalMap | None = None  # newest map taken by the worker
        self._active = False  # the worker processes maps only while active
        self._worker: threading.Thread | None = None
        self._worker_stop = threading.Event()
        self._abandoned_last = False  # the previous map's work was abandoned: finish this one
        self.stats = {
            "maps_received": 0, "maps_processed": 0, "maps_coalesced": 0, "maps_abandoned": 0, "maps_rejected": 0, "callback_errors": 0, "upkeeps": 0,
        }
        self.last_inference_ms = float("nan")
        self.last_map_size = 0
        self.start(self.params["autostart"])

    # ------------------------------------------------------------------ lifecycle
    def configure_resources(self) -> str | None:
        """Everything but the parameters; a missing or refused model does not fail the
        transition: the node runs and says why, as at start-up without lifecycle."""
        p = self.params
        self.semantic_pub = self.create_lifecycle_publisher(SemanticMap, p["semantic_map_topic"], LATCHED)
        self.novelty_pub = self.create_lifecycle_publisher(Float64, p["novelty_topic"], STREAM)
        self.marker_pub = self.create_lifecycle_publisher(MarkerArray, p["markers_topic"], LATCHED)
        self.diagnostics_pub = self.create_lifecycle_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self._load_model(p["model_path"], p["method"])
        self._subscription = self.create_subscription(TopologicalMap, p["topo_map_topic"], self._on_map, LATCHED)
        self._timer = self.create_timer(p["diagnostics_period"], self._publish_diagnostics)
        self._servers = [
            self.create_service(LoadModel, "~/load_model", self._on_load_model),
            self.create_service(Infer, "~/infer", self._on_infer),
        ]
        self._start_worker()
        return None

    def release_resources(self) -> None:
        self._stop_worker()  # first: it publishes with what is destroyed below
        for server in self._servers:
            self.destroy_service(server)
        self.destroy_timer(self._timer)
        self.destroy_subscription(self._subscription)
        for publisher in (self.semantic_pub, self.novelty_pub, self.marker_pub, self.diagnostics_pub):
            self.destroy_lifecycle_publisher(publisher)
        with self._lock:  # a new configuration receives the latched map again
            self._latest = self._last = None
        self.model, self.model_status = None, "not configured"

    def activate_work(self) -> str | None:
        with self._lock:
            self._active = True
            self._requeue_last()  # also what deactivation cut off mid-inference
            self._lock.notify()
        return None

    def deactivate_work(self) -> None:
        with self._lock:
            self._active = False

    @property
    def _configured(self) -> bool:
        return self._state_machine.current_state[1] in ("inactive", "active")

    # ------------------------------------------------------------------ model
    def _load_model(self, path: str, method: str) -> None:
        """The configured model: without a usable one the node runs and says why."""
        if not path:
            self.model, self.model_status = None, "no model_path set"
            self.get_logger().warning("no model_path set: not publishing beliefs until one is set")
            return
        try:
            self._use_model(load_model(Path(path), method), path, method)
        except ModelLoadError as exc:
            self.model, self.model_status = None, str(exc)
            self.get_logger().error(f"cannot use model: {exc}; not publishing beliefs until model_path is fixed")

    def _use_model(self, model: LoadedModel, path: str, method: str) -> None:
        self.model, self.model_status = model, f"loaded {path}"
        self.get_logger().info(f"loaded {method} model {path} (categories: {', '.join(model.categories)})")
        with self._lock:  # beliefs of the newest map under the new model
            self._requeue_last()

    def _on_parameters(self, parameters: list[Parameter], proposed: dict) -> str | None:
        """A new ``model_path`` or ``method``: load and check the file first, and keep the
        working model (refusing the change with the reason) if it cannot be used. While
        unconfigured the value is only stored: configuring loads it."""
        changed = {p.name for p in parameters}
        if not changed & {"model_path", "method"} or not self._configured:
            return None
        path, method = proposed["model_path"], proposed["method"]
        if not path:
            return "model_path cannot be emptied at run time: set another model file instead"
        try:
            model = load_model(Path(path), method)
        except ModelLoadError as exc:
            self.get_logger().error(f"kept the current model: {exc}")
            return str(exc)
        except Exception as exc:  # e.g. out of memory: still refuse, never take the node down
            self.stats["callback_errors"] += 1
            self.get_logger().error(f"kept the current model: {type(exc).__name__}: {exc}")
            return f"{path}: {type(exc).__name__}: {exc}"
        if self.model is not None and set(model.categories) != set(self.model.categories):
            self.get_logger().info(
                f"the new model's categories {list(model.categories)} differ from the previous model's: maps in"
                f" {list(self.model.categories)} will be rejected"
            )
        self._use_model(model, path, method)
        return None

    # ------------------------------------------------------------------ services
    @answering("load_model")
    def _on_load_model(self, request: LoadModel.Request, response: LoadModel.Response) -> LoadModel.Response:
        """Set both parameters in one atomic change: the parameter callback loads and checks
        the file once, and the parameters then name the model in use (or nothing changes)."""
        method = request.method or self.params["method"]
        result = self.set_parameters_atomically([Parameter("model_path", value=request.path), Parameter("method", value=method)])
        response.success = result.successful
        response.message = self.model_status if result.successful else result.reason
        return response

    @answering("infer")
    def _on_infer(self, request: Infer.Request, response: Infer.Response) -> Infer.Response:
        model = self.model
        if model is None:
            response.message = f"no model: {self.model_status}"
            return response
        try:
            beliefs = self._beliefs(request.map, model)[1]
        except MessageError as exc:
            response.message = f"refused the map: {exc}"
            self.get_logger().warning(f"infer: {response.message}")
            return response
        response.success, response.message = True, f"beliefs of {len(beliefs.place_ids)} places"
        response.semantic_map = semantic_map_msg(request.map, beliefs, model.method)
        return response

    # ------------------------------------------------------------------ maps
    @guarded("a TopologicalMap")
    def _on_map(self, msg: TopologicalMap) -> None:
        with self._lock:
            self.stats["maps_received"] += 1
            if self._latest is not None:
                self.stats["maps_coalesced"] += 1
            self._latest = msg
            self._lock.notify()

    def _requeue_last(self) -> None:
        """With ``_lock`` held: answer the last map again unless a newer one waits."""
        if self._latest is None and self._last is not None:
            self._latest = self._last
            self._lock.notify()

    def _start_worker(self) -> None:
        self._worker_stop = threading.Event()  # its own: a worker outliving its join still stops
        self._worker = threading.Thread(target=self._work, args=(self._worker_stop,), name="spn_inference_worker", daemon=True)
        self._worker.start()

    def _stop_worker(self) -> None:
        """End the worker once the map it is on, if any, is done (cleanup, shutdown, destroy)."""
        if self._worker is None:
            return
        with self._lock:
            self._worker_stop.set()
            self._lock.notify()
        self._worker.join(timeout=WORKER_JOIN_TIMEOUT_S)
        if self._worker.is_alive():
            self.get_logger().warning(f"the worker is still inferring after {WORKER_JOIN_TIMEOUT_S} s; it ends with that map")
        self._worker = None

    def _next_map(self, stop: threading.Event) -> TopologicalMap | None:
        """The newest map once active (None: stop)."""
        with self._lock:
            self._lock.wait_for(lambda: stop.is_set() or (self._active and self._latest is not None))
            if stop.is_set():
                return None
            msg, self._latest = self._latest, None
            self._last = msg
            return msg

    def _work(self, stop: threading.Event) -> None:
        while (msg := self._next_map(stop)) is not None:
            try:
                self._process(msg)
            except Exception as exc:  # a bug in inference must not stop the node: log and go on
                if stop.is_set() or not self.context.ok():  # shutting down: the publishers are gone
                    return
                self.stats["maps_rejected"] += 1
                self.get_logger().error(f"inference failed on TopologicalMap revision {msg.revision}: {type(exc).__name__}: {exc}")

    def _process(self, msg: TopologicalMap) -> None:
        model = self.model
        if model is None:
            return
        abandon = self.params["abandon_superseded"] and not self._abandoned_last
        try:
            topo_map, result = self._beliefs(msg, model, self._newer_map_waiting if abandon else None)
        except MessageError as exc:
            self.stats["maps_rejected"] += 1
            self.get_logger().error(f"rejected TopologicalMap revision {msg.revision}: {exc}")
            return
        except Superseded:
            self.stats["maps_abandoned"] += 1
            self._abandoned_last = True
            self.get_logger().debug(f"abandoned TopologicalMap revision {msg.revision}: a newer map is waiting")
            return
        self._abandoned_last = False
        self.stats["maps_processed"] += 1
        self.semantic_pub.publish(semantic_map_msg(msg, result, model.method))
        self.novelty_pub.publish(Float64(data=float(result.novelty)))
        if self.params["publish_markers"]:
            confidence = result.marginals.max(axis=1)
            self.marker_pub.publish(map_markers(topo_map, msg.header.stamp, msg.header.frame_id or "map", result.mpe, confidence))
        self._upkeep(model)

    def _upkeep(self, model: LoadedModel) -> None:
        """The model's deferred work (a fresh partitioning of a drifted map), after the
        beliefs are out: off the path from map to beliefs. Optional: a model without
        ``upkeep`` (a plug-in method's, say) defers nothing."""
        upkeep = getattr(model, "upkeep", None)
        if upkeep is None:
            return
        with self._inference_lock:
            if upkeep():
                self.stats["upkeeps"] += 1

    def _newer_map_waiting(self) -> bool:
        """Whether a map newer than the one being answered has arrived (a plain read: the
        worker asks it between inference steps)."""
        return self._latest is not None

    def _beliefs(self, msg: TopologicalMap, model: LoadedModel, should_stop: StopCheck | None = None) -> tuple[TopoMap, Beliefs]:
        """The checked map and its beliefs under ``model``; MessageError says why a map is
        refused, :class:`Superseded` that ``should_stop`` asked to stop."""
        limits = MapLimits(self.params["max_places"], self.params["max_degree"])
        if (reason := limits.problem(len(msg.place_ids), msg.edge_a, msg.edge_b)) is not None:
            raise MessageError(reason)
        topo_map = msg_to_topo_map(msg)
        if len(topo_map) == 0:
            raise MessageError("the map has no places: nothing to infer")
        with self._inference_lock:
            start = time.perf_counter()
            try:
                result = model.infer(topo_map, partitions=self.params["partitions"], seed=self.params["seed"], should_stop=should_stop)
            except CategoryMismatchError as exc:  # every model checks the map's categories against its own
                raise MessageError(str(exc)) from exc
            self.last_inference_ms = (time.perf_counter() - start) * 1e3
        self.last_map_size = len(topo_map)
        self.get_logger().debug(f"inference on {len(topo_map)} places took {self.last_inference_ms:.1f} ms")
        return topo_map, result

    def _publish_diagnostics(self) -> None:
        level = ERROR if self.model is None else (WARN if self.stats["maps_rejected"] else OK)
        values = {
            **self.stats,
            "model": self.model_status,
            "method": self.params["method"],
            "last_inference_ms": f"{self.last_inference_ms:.2f}",
            "last_map_places": self.last_map_size,
        }
        message = "beliefs published" if self.model is not None else f"no beliefs: {self.model_status}"
        self.diagnostics_pub.publish(
            diagnostic_array(self.get_clock().now().to_msg(), self.get_fully_qualified_name(), "beliefs", level, message, values)
        )

    def destroy_node(self) -> None:
        """Join the worker even when nothing shut the node down (Ctrl-C while active)."""
        self._stop_worker()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    """``spn_inference [--respawn] [--ros-args ...]``, over UDPv4 unless the user chose the
    transports (:func:`~topo_spn.ros.discovery.use_udp_transport`: a restarted node gets
    its latched map seconds sooner). With ``--respawn`` the node runs in a child of a
    process that has done the imports, and is forked again at once if it dies
    (:mod:`topo_spn.ros.respawn`)."""
    respawn, args = take_flag(list(sys.argv if argv is None else argv), RESPAWN_FLAG)
    use_udp_transport()
    if not respawn:
        return spin_nodes("spn_inference", [SpnInferenceNode], args)
    for name in method_names():  # what a child would import when it loads its model
        get_method(name)
    return respawning(lambda: spin_nodes("spn_inference", [SpnInferenceNode], args), "spn_inference")


if __name__ == "__main__":
    sys.exit(main())
