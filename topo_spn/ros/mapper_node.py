"""``topo_mapper``: the topological-mapping node (a thin adapter around
:class:`~topo_spn.mapping.mapper.TopologicalMapper`).

Subscribes to the occupancy grid (``map``, latched like map_server's), the robot pose
(``amcl_pose``), optional place-classifier likelihoods (``place_evidence``) and optional
room annotations (``rooms``); publishes the topological map (``topo_map``, latched) and
RViz markers (``topo_map/markers``) whenever the map changes. With
``classifier_model_path`` the places get a place classifier's likelihoods as evidence, from
the grid as mapped at that time (:mod:`topo_spn.mapping.classifier_evidence`): the places an
update touches, and every place when a new grid arrives; placeholders only where the grid
around them is known well enough. With ``label_visited_from_rooms`` the visited places
instead take the class of the annotated room they lie in (annotated datasets only).

A managed (lifecycle) node (:class:`~topo_spn.ros.managed.ManagedNode`): configuring it
loads the classifier and creates its topics, activating it starts mapping; with
``autostart`` (the default) it does both at start-up. While it is not active, poses and
evidence are dropped; the latched inputs (grid, rooms) are kept, as their publishers send
them only once. Its services work in every state:

``~/save_map`` (SaveMap)  the map, the latest grid and the mapped poses to a new bag
                          (:mod:`topo_spn.mapping.snapshot`; an existing path is refused)
``~/load_map`` (LoadMap)  resume from such a bag (a bad one is refused, the map kept)
``~/reset``    (Trigger)  forget the map and start an empty one of a higher revision

The map is published at once when active, else on activation.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from std_msgs.msg import Float32MultiArray
from std_srvs.srv import Trigger
from topo_spn_msgs.msg import RoomAnnotations, TopologicalMap
from topo_spn_msgs.srv import LoadMap, SaveMap
from visualization_msgs.msg import MarkerArray

from topo_spn.data.msg_types import pose_from_msg, rooms_from_msg
from topo_spn.graph.categories import CategorySet, available_category_sets, load_category_set
from topo_spn.classifier.file import ClassifierFileError, load_place_classifier
from topo_spn.mapping.classifier_evidence import DEFAULT_MAX_UNKNOWN_SHARE, ClassifierEvidence, ClassifierEvidenceError
from topo_spn.mapping.config import MapperConfig
from topo_spn.mapping.labelling import label_points
from topo_spn.mapping.mapper import InputLimits, MapperInputError, TopologicalMapper, grid_from_flat, planar_rotation_problem
from topo_spn.mapping.snapshot import SnapshotError, load_snapshot, save_snapshot
from topo_spn.mapping.thinning import far_enough
from topo_spn.ros.conversions import topo_map_to_msg
from topo_spn.ros.diagnostics import OK, WARN, diagnostic_array
from topo_spn.ros.guard import answering, guarded
from topo_spn.ros.managed import AUTOSTART, ManagedNode
from topo_spn.ros.markers import map_markers
from topo_spn.ros.parameters import ParameterValueError, ParamSpec, declare
from topo_spn.ros.qos import LATCHED, STREAM
from topo_spn.ros.spinning import spin_nodes


LIMITS = InputLimits()
MAPPER = MapperConfig()  # the mapping parameters' defaults, shared with the offline mapper


def _parameter_specs() -> list[ParamSpec]:
    sets = tuple(available_category_sets())
    return [
        ParamSpec("map_topic", "map", "occupancy grid input (nav_msgs/OccupancyGrid)", read_only=True),
        ParamSpec("pose_topic", "amcl_pose", "robot pose input (geometry_msgs/PoseWithCovarianceStamped)", read_only=True),
        ParamSpec("odom_topic", "", "optional nav_msgs/Odometry pose input instead of / besides pose_topic (empty: off)", read_only=True),
        ParamSpec("evidence_topic", "place_evidence", "place-classifier likelihoods, one per category (std_msgs/Float32MultiArray)", read_only=True),
        ParamSpec("rooms_topic", "rooms", "room annotations (topo_spn_msgs/RoomAnnotations), used with label_visited_from_rooms", read_only=True),
        ParamSpec("topo_map_topic", "topo_map", "topological map output (latched)", read_only=True),
        ParamSpec("markers_topic", "topo_map/markers", "RViz markers output", read_only=True),
        ParamSpec("map_frame", "map", "frame of place positions (REP-105)", read_only=True),
        ParamSpec("category_set", "thesis4", "category set of the published map", choices=sets, read_only=True),
        ParamSpec("label_visited_from_rooms", False, "label visited places with the class of the annotated room they lie in"),
        ParamSpec("classifier_model_path", "", "place classifier file (`topo-spn train --method place_classifier`): places get its likelihoods as evidence (empty: off)", read_only=True),
        ParamSpec("classifier_max_unknown_share", DEFAULT_MAX_UNKNOWN_SHARE, "placeholders get classifier evidence only if at most this share of their scan's rays end in unknown space", min_value=0.0, max_value=1.0, read_only=True),
        ParamSpec("place_separation", MAPPER.place_separation, "d_n: preferred distance between places (m)", min_value=0.3, max_value=5.0, read_only=True),
        ParamSpec("window_size", MAPPER.window_size, "side of the square window around the robot that one update works in (m)", min_value=2.0, max_value=50.0, read_only=True),
        ParamSpec("sensor_range", MAPPER.sensor_range, "placeholders are proposed within this line-of-sight range (m)", min_value=0.5, max_value=30.0, read_only=True),
        ParamSpec("gibbs_sweeps", MAPPER.gibbs_sweeps, "Gibbs sweeps of the placeholder selection", min_value=1, max_value=10000, read_only=True),
        ParamSpec("seed", MAPPER.seed, "seed of the placeholder selection (same inputs, same map)", min_value=0, max_value=2**31 - 1, read_only=True),
        ParamSpec("min_resolution", LIMITS.min_resolution, "grids with finer cells are refused (m)", min_value=1e-4, max_value=1.0, read_only=True),
        ParamSpec("max_resolution", LIMITS.max_resolution, "grids with coarser cells are refused (m)", min_value=0.01, max_value=100.0, read_only=True),
        ParamSpec("max_grid_cells", LIMITS.max_cells, "grids with more cells are refused", min_value=1, max_value=4_000_000_000, read_only=True),
        ParamSpec("max_coordinate", LIMITS.max_coordinate, "grid origins, extents and poses beyond this are refused (m)", min_value=1.0, max_value=1e9, read_only=True),
        ParamSpec("diagnostics_period", 1.0, "seconds between /diagnostics messages", min_value=0.1, max_value=60.0, read_only=True),
        ParamSpec("min_update_distance", MAPPER.min_update_distance, "a pose is mapped this far in a straight line from the last mapped one, or sooner when the grid or evidence changed (m; the offline mapper's rule)", min_value=0.0, max_value=10.0),
        ParamSpec("publish_markers", True, "publish RViz markers"),
        AUTOSTART,
    ]


class TopoMapperNode(ManagedNode):
    def __init__(self) -> None:
        super().__init__("topo_mapper")
        self.params = declare(self, _parameter_specs(), self._on_parameters)
        p = self.params
        self.category_set: CategorySet = load_category_set(p["category_set"])
        config = MapperConfig(
            place_separation=p["place_separation"], window_size=p["window_size"], sensor_range=p["sensor_range"],
            gibbs_sweeps=p["gibbs_sweeps"], seed=p["seed"], min_update_distance=p["min_update_distance"],
        )
        self.mapper = TopologicalMapper(self.category_set.categories(drop_unknown=True), config)
        self.limits = InputLimits(p["min_resolution"], p["max_resolution"], p["max_grid_cells"], p["max_coordinate"])
        self.classifier: ClassifierEvidence | None = None
        self.stats = {"grids_received": 0, "poses_received": 0, "inputs_rejected": 0, "callback_errors": 0, "maps_published": 0}
        self._pending_grid = None
        self._pending_evidence = None
        self._rooms = []
        self._last_pose: tuple[float, float] | None = None
        self._poses: list[tuple[float, float, float, float]] = []  # (t, x, y, yaw) of each update: saved with the map
        self._waiting_logged = False
        self._map_unpublished = False  # changed by a service while the publisher was off
        self.map_pub: Any = None  # the lifecycle publishers and inputs exist while configured
        self.marker_pub: Any = None
        self.diagnostics_pub: Any = None
        self._inputs: list[Subscription] = []
        self._diagnostics_timer: Timer | None = None
        self.create_service(SaveMap, "~/save_map", self._on_save_map)
        self.create_service(LoadMap, "~/load_map", self._on_load_map)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.start(p["autostart"])
        if p["autostart"] and not self.is_active:
            # nothing else would configure it: end the process, as an invalid parameter does
            raise ParameterValueError("could not configure and activate at start-up (the reason is logged above)")

    def _on_parameters(self, parameters: list[Parameter], proposed: dict[str, Any]) -> str | None:
        """``min_update_distance`` is the one mapper setting that may change at run time: it
        only decides which poses reach the mapper, so the next pose is thinned by the new value."""
        if any(parameter.name == "min_update_distance" for parameter in parameters):
            self.mapper.config = replace(self.mapper.config, min_update_distance=proposed["min_update_distance"])
        return None

    # ------------------------------------------------------------------ lifecycle
    def configure_resources(self) -> str | None:
        p = self.params
        try:
            self.classifier = self._load_classifier(p["classifier_model_path"], p["classifier_max_unknown_share"])
        except (ClassifierFileError, ClassifierEvidenceError) as exc:
            return f"classifier_model_path: {exc}"
        self.map_pub = self.create_lifecycle_publisher(TopologicalMap, p["topo_map_topic"], LATCHED)
        self.marker_pub = self.create_lifecycle_publisher(MarkerArray, p["markers_topic"], LATCHED)
        self.diagnostics_pub = self.create_lifecycle_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self._inputs = [
            self.create_subscription(OccupancyGridMsg, p["map_topic"], self._on_grid, LATCHED),
            self.create_subscription(PoseWithCovarianceStamped, p["pose_topic"], self._on_pose, STREAM),
            self.create_subscription(Float32MultiArray, p["evidence_topic"], self._on_evidence, STREAM),
            self.create_subscription(RoomAnnotations, p["rooms_topic"], self._on_rooms, LATCHED),
        ]
        if p["odom_topic"]:
            self._inputs.append(self.create_subscription(Odometry, p["odom_topic"], self._on_pose, STREAM))
        self._diagnostics_timer = self.create_timer(p["diagnostics_period"], self._publish_diagnostics)
        self.get_logger().info(
            f"mapping {self.resolve_topic_name(p['map_topic'])} + {self.resolve_topic_name(p['pose_topic'])} "
            f"-> {self.map_pub.topic_name} ({self.category_set.name}: {', '.join(self.mapper.topo_map.categories)})"
        )
        return None

    def release_resources(self) -> None:
        for subscription in self._inputs:
            self.destroy_subscription(subscription)
        if self._diagnostics_timer is not None:
            self.destroy_timer(self._diagnostics_timer)
        for publisher in (self.map_pub, self.marker_pub, self.diagnostics_pub):
            self.destroy_lifecycle_publisher(publisher)
        self._inputs, self._diagnostics_timer = [], None
        self.map_pub = self.marker_pub = self.diagnostics_pub = None
        self.classifier = None

    def activate_work(self) -> str | None:
        """Publish a map that a service changed while the publisher was off."""
        if self._map_unpublished:
            self._publish(self.get_clock().now().to_msg())
        return None

    def _load_classifier(self, path: str, max_unknown_share: float) -> ClassifierEvidence | None:
        """The place classifier, or None (off); raises when the file cannot serve the map's
        categories (configuring fails with the reason)."""
        if not path:
            return None
        categories = self.mapper.topo_map.categories
        evidence = ClassifierEvidence.for_categories(load_place_classifier(path), categories, max_unknown_share)
        self.get_logger().info(f"place evidence from the classifier {path} ({', '.join(categories)})")
        return evidence

    # ------------------------------------------------------------------ services
    @answering("save_map")
    def _on_save_map(self, request: SaveMap.Request, response: SaveMap.Response) -> SaveMap.Response:
        return self._answer("save_map", response, lambda: self._save(request.path))

    @answering("load_map")
    def _on_load_map(self, request: LoadMap.Request, response: LoadMap.Response) -> LoadMap.Response:
        return self._answer("load_map", response, lambda: self._load(request.path))

    @answering("reset")
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        return self._answer("reset", response, self._reset)

    def _answer(self, service: str, response: Any, action: Callable[[], str]) -> Any:
        """Fill ``response`` (success, message) from ``action``, which returns what it did;
        a refusal (:class:`SnapshotError`) is the message, logged once."""
        try:
            response.message, response.success = action(), True
            self.get_logger().info(f"{service}: {response.message}")
        except SnapshotError as exc:
            response.message, response.success = str(exc), False
            self.get_logger().error(f"{service} refused: {exc}")
        return response

    def _save(self, path: str) -> str:
        """Save the map with the latest grid: one received but not yet mapped is newer than
        the mapper's, and it is what the map goes on from."""
        if not path:
            raise SnapshotError("no path given")
        grid = self._pending_grid if self._pending_grid is not None else self.mapper.grid
        poses = np.array(self._poses, dtype=np.float64).reshape(-1, 4)
        written = save_snapshot(Path(path).expanduser(), self.mapper.topo_map, grid, poses)
        return f"saved {self._describe_map()} and {len(poses)} poses to {written}"

    def _load(self, path: str) -> str:
        """Resume from a saved map. A grid received but not yet mapped stays pending: it is
        newer than the bag's, and map_server sends it only once."""
        snapshot = load_snapshot(self.mapper, Path(path).expanduser(), self.limits)
        self._poses = [tuple(row) for row in snapshot.poses.tolist()]
        self._last_pose = None  # the next pose updates the loaded map
        self._publish(self.get_clock().now().to_msg())
        return f"loaded {self._describe_map()} and {len(self._poses)} poses from {path}"

    def _reset(self) -> str:
        self.mapper.reset()
        self._poses, self._last_pose = [], None
        self._publish(self.get_clock().now().to_msg())
        return f"started a new map ({self._describe_map()})"

    def _describe_map(self) -> str:
        topo_map = self.mapper.topo_map
        placeholders = sum(p.placeholder for p in topo_map.places.values())
        return f"map revision {topo_map.revision}: {len(topo_map)} places ({placeholders} placeholders), {topo_map.num_edges} edges"

    # ------------------------------------------------------------------ inputs
    def _reject(self, what: str, reason: str) -> None:
        self.stats["inputs_rejected"] += 1
        self.get_logger().error(f"ignored {what}: {reason}")

    @guarded("an occupancy grid")
    def _on_grid(self, msg: OccupancyGridMsg) -> None:
        self.stats["grids_received"] += 1
        info = msg.info
        o = info.origin.orientation
        try:
            if (problem := planar_rotation_problem((o.x, o.y, o.z, o.w))) is not None or abs(o.z) > 1e-9:
                raise MapperInputError(problem or "occupancy grids with a rotated origin are not supported")
            self._pending_grid = grid_from_flat(
                msg.data, info.width, info.height, info.resolution, info.origin.position.x, info.origin.position.y, self.limits
            )
        except MapperInputError as exc:
            self._reject("an occupancy grid", str(exc))
            return
        self.get_logger().info(f"occupancy grid {info.width} x {info.height} at {info.resolution:.3f} m")

    @guarded("place evidence")
    def _on_evidence(self, msg: Float32MultiArray) -> None:
        if self.is_active:
            self._pending_evidence = list(msg.data)

    @guarded("room annotations")
    def _on_rooms(self, msg: RoomAnnotations) -> None:
        self._rooms = rooms_from_msg(msg)
        self.get_logger().info(f"{len(self._rooms)} room annotations")
        visited = [p.id for p in self.mapper.topo_map.places.values() if not p.placeholder]
        if self.is_active and self.params["label_visited_from_rooms"] and self._label_visited(visited):
            self._publish(msg.header.stamp)

    @guarded("a pose")
    def _on_pose(self, msg: PoseWithCovarianceStamped | Odometry) -> None:
        """A pose from AMCL (PoseWithCovarianceStamped) or odometry (Odometry): both carry
        ``pose.pose.position`` and a header. Dropped while the node is not active."""
        if not self.is_active:
            return
        self.stats["poses_received"] += 1
        position, o = msg.pose.pose.position, msg.pose.pose.orientation
        x, y = position.x, position.y
        if (problem := self.limits.pose_problem(x, y, (o.x, o.y, o.z, o.w))) is not None:
            self._reject("a pose", problem)
            return
        if self.mapper.grid is None and self._pending_grid is None:
            if not self._waiting_logged:
                self.get_logger().info("waiting for an occupancy grid before mapping")
                self._waiting_logged = True
            return
        moved = far_enough(self._last_pose, (x, y), self.mapper.config.min_update_distance)
        if not (moved or self._pending_grid is not None or self._pending_evidence is not None):
            return
        new_grid = self._pending_grid is not None
        try:
            update = self.mapper.update(self._pending_grid, (x, y), self._pending_evidence)
        except MapperInputError as exc:
            self._reject("a mapping input", str(exc))
            self._pending_evidence = None
            return
        self._pending_grid, self._pending_evidence = None, None
        if update.skipped:
            self.get_logger().warning(f"pose ({x:.2f}, {y:.2f}) skipped: {update.skipped}", throttle_duration_sec=5.0)
            return
        self._last_pose = (x, y)
        self._record_pose(msg)
        touched = [p.id for p in (*update.added_places, *update.changed_places) if not p.placeholder]
        labelled = self.params["label_visited_from_rooms"] and self._label_visited(touched)
        if self.classifier is not None:
            # a new grid can change what every place sees; otherwise only the places this update touched
            topo_map = self.mapper.topo_map
            ids = list(topo_map.places) if new_grid else [p.id for p in (*update.added_places, *update.changed_places) if p.id in topo_map]
            labelled = self.classifier.label(topo_map, self.mapper.grid, ids) > 0 or labelled
        if not update.empty or labelled:
            self._publish(msg.header.stamp)

    def _label_visited(self, place_ids: list[int]) -> bool:
        """Give these visited places the class of the annotated room they lie in (places in
        no room, or in a room of a class outside the map's set, stay unknown); True when any
        category changed."""
        if not place_ids or not self._rooms:
            return False
        topo_map = self.mapper.topo_map
        xy = np.array([(topo_map.places[i].x, topo_map.places[i].y) for i in place_ids])
        changed = False
        for place_id, raw in zip(place_ids, label_points(xy, self._rooms)):
            label = self.category_set.mapping.get(raw)
            if label in topo_map.categories and topo_map.places[place_id].category != label:
                topo_map.set_category(place_id, label)
                changed = True
        return changed

    def _record_pose(self, msg: PoseWithCovarianceStamped | Odometry) -> None:
        """Keep the pose of an update for save_map; a bag keeps time order only, so a stamp
        older than the last (AMCL and odometry stamps mixed) is kept at the last one's time."""
        t, x, y, yaw = pose_from_msg(msg)
        last = self._poses[-1][0] if self._poses else 0.0
        self._poses.append((max(t, last), x, y, yaw))

    def _publish(self, stamp) -> None:
        """Publish the map (and markers), or, while the publishers are off, on activation."""
        if self.map_pub is None or not self.map_pub.is_activated:
            self._map_unpublished = True
            return
        topo_map = self.mapper.topo_map
        self.map_pub.publish(topo_map_to_msg(topo_map, stamp, self.params["map_frame"]))
        self.stats["maps_published"] += 1
        self._map_unpublished = False
        if self.params["publish_markers"]:
            self.marker_pub.publish(map_markers(topo_map, stamp, self.params["map_frame"]))

    def _publish_diagnostics(self) -> None:
        level = WARN if self.stats["inputs_rejected"] or self.stats["callback_errors"] else OK
        values = {**self.stats, "places": len(self.mapper.topo_map)}
        self.diagnostics_pub.publish(
            diagnostic_array(self.get_clock().now().to_msg(), self.get_fully_qualified_name(), "map", level, "mapping", values)
        )


def main(argv: list[str] | None = None) -> int:
    return spin_nodes("topo_mapper", [TopoMapperNode], argv)


if __name__ == "__main__":
    sys.exit(main())
