"""Write live topics to a rosbag2: the pip-only stand-in for ``ros2 bag record``.

Subscriptions are raw (serialized CDR), with QoS matched to the publishers, and the bytes
go into the bag unchanged. The bag is built under a staging name
(:class:`~topo_spn.data.bags.StagedBag`) and a :class:`BagRecorder` is a context manager:
leaving its block normally renames the bag into place, an exception discards it, so a
failed recording never leaves a half-written bag under the target name.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from rclpy.node import Node
from rosbags.rosbag2 import Writer

from topo_spn.data.bags import STORAGES, StagedBag
from topo_spn.data.msg_types import open_typestore
from topo_spn.ros.introspection import message_class, wait_for_topic
from topo_spn.ros.qos import qos_matching_publishers


@dataclass
class RecordStats:
    messages: dict[str, int] = field(default_factory=dict)


class BagRecorder:
    """Records ``topics`` from ``node`` into a new bag at ``path`` while ``node`` spins.

    Subscribed (after each topic's publisher is discovered) on construction; use it as
    ``with BagRecorder(...) as recorder:`` around the spinning, and destroy ``node`` only
    after the block, which commits the bag on normal exit and discards it on an exception.
    """

    def __init__(self, node: Node, path: Path, topics: list[str], storage: str = "mcap", discovery_timeout_s: float = 10.0) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: exists already; choose a new bag path")
        if storage not in STORAGES:
            raise ValueError(f"unknown storage {storage!r}; use one of {sorted(STORAGES)}")
        self.stats = RecordStats()
        self.node = node
        typestore = open_typestore()
        self._staged = StagedBag(self.path)
        self._writer = Writer(self._staged.target, version=9, storage_plugin=STORAGES[storage])
        self._writer.open()
        try:
            self._subscribe(topics, typestore, discovery_timeout_s)
        except Exception as exc:  # no bag, and no staging folder left behind
            self.__exit__(type(exc), exc, exc.__traceback__)
            raise

    def _subscribe(self, topics: list[str], typestore, discovery_timeout_s: float) -> None:
        node = self.node
        for topic in (node.resolve_topic_name(t) for t in topics):
            msgtype = wait_for_topic(node, topic, discovery_timeout_s)[0]
            connection = self._writer.add_connection(topic, msgtype, typestore=typestore)
            self.stats.messages[topic] = 0
            node.create_subscription(
                message_class(msgtype),
                topic,
                lambda raw, c=connection, t=topic: self._write(c, t, raw),
                qos_matching_publishers(node, topic),
                raw=True,
            )

    def _write(self, connection, topic: str, raw: bytes) -> None:
        self._writer.write(connection, time.time_ns(), raw)
        self.stats.messages[topic] += 1

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, traceback: TracebackType | None
    ) -> None:
        """Finish the bag; move it to its final path only if the block ended normally."""
        try:
            self._writer.close()
            if exc_type is None:
                self._staged.commit()
        finally:
            self._staged.discard()
