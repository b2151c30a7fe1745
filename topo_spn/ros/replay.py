"""Publish a rosbag2 onto live topics: the pip-only stand-in for ``ros2 bag play``.

Messages go out as the serialized CDR bytes stored in the bag (no deserialisation), on
publishers whose QoS follows the bag's offered QoS, so latched topics (``/map``,
``/topo_map``) stay latched. Timing is the bag's, scaled by ``rate``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from rclpy.node import Node
from rosbags.rosbag2 import Reader

from topo_spn.data.bags import BagError, check_bag
from topo_spn.data.msg_types import open_typestore
from topo_spn.ros.introspection import IntrospectionError, message_class
from topo_spn.ros.qos import is_latched, qos_of_bag_connection


@dataclass(frozen=True)
class ReplayStats:
    messages: int
    topics: tuple[str, ...]
    duration_s: float
    warnings: tuple[str, ...] = ()  # what --skip-corrupt skipped past


def _decodes(typestore, raw: bytes, msgtype: str) -> bool:
    """Whether ``raw`` deserialises as ``msgtype`` (damaged payloads raise almost anything)."""
    try:
        typestore.deserialize_cdr(raw, msgtype)
    except Exception:
        return False
    return True


class BagReplayer:
    """Replays one bag through publishers of ``node``; keep the node alive to keep latched data."""

    def __init__(
        self, node: Node, bag: Path, topics: Iterable[str] | None = None, rate: float = 1.0, skip_corrupt: bool = False
    ) -> None:
        if not rate > 0:
            raise ValueError(f"replay rate must be > 0, got {rate}")
        self.node, self.bag, self.rate = node, Path(bag), rate
        self.wanted = None if topics is None else set(topics)
        self.skip_corrupt = skip_corrupt
        self._publishers: dict[str, object] = {}
        self._warnings: list[str] = []

    def play(self, wait_for_subscribers_s: float = 0.0) -> ReplayStats:
        """Publish every selected message at its (scaled) bag time; blocks until done.

        ``wait_for_subscribers_s``: wait up to this long for at least one subscriber on each
        non-latched topic before starting, so early stream messages are not lost to discovery.
        """
        try:
            check_bag(self.bag)
        except BagError as exc:
            if not self.skip_corrupt:
                raise
            self._warnings.append(f"{exc}; replaying what can be read")
        try:
            with Reader(self.bag) as reader:
                return self._play(reader, wait_for_subscribers_s)
        except (BagError, IntrospectionError):
            raise
        except Exception as exc:  # rosbags raises many types for a damaged bag
            raise BagError(f"{self.bag}: cannot replay bag: {type(exc).__name__}: {exc}") from exc

    def _play(self, reader: Reader, wait_for_subscribers_s: float) -> ReplayStats:
        connections = [c for c in reader.connections if self.wanted is None or c.topic in self.wanted]
        if self.wanted and (missing := self.wanted - {c.topic for c in connections}):
            raise BagError(f"{self.bag}: no such topic(s) in bag: {', '.join(sorted(missing))}")
        for conn in connections:
            if conn.topic not in self._publishers:
                self._publishers[conn.topic] = self.node.create_publisher(
                    message_class(conn.msgtype), conn.topic, qos_of_bag_connection(conn)
                )
        self._wait_for_subscribers(connections, wait_for_subscribers_s)
        count, skipped, first_ns, t_start = 0, 0, None, time.monotonic()
        typestore = open_typestore() if self.skip_corrupt else None
        messages = reader.messages(connections=connections)
        while True:
            try:
                conn, timestamp, raw = next(messages)
            except StopIteration:
                break
            except Exception as exc:  # a damaged chunk: with --skip-corrupt, stop there
                if not self.skip_corrupt:
                    raise
                self._warnings.append(f"{self.bag}: stopped at unreadable data: {type(exc).__name__}: {exc}")
                break
            if typestore is not None and not _decodes(typestore, raw, conn.msgtype):
                skipped += 1
                continue
            first_ns = timestamp if first_ns is None else first_ns
            delay = (timestamp - first_ns) * 1e-9 / self.rate - (time.monotonic() - t_start)
            if delay > 0:
                time.sleep(delay)
            self._publishers[conn.topic].publish(bytes(raw))
            count += 1
        if skipped:
            self._warnings.append(f"{self.bag}: skipped {skipped} messages that do not decode")
        listed = sum(conn.msgcount for conn in connections)
        if count + skipped < listed:
            problem = f"{self.bag}: truncated bag: replayed {count} of the {listed} messages listed in metadata.yaml"
            if not self.skip_corrupt:
                raise BagError(problem)
            self._warnings.append(problem)
        return ReplayStats(count, tuple(sorted(self._publishers)), time.monotonic() - t_start, tuple(self._warnings))

    def _wait_for_subscribers(self, connections, timeout_s: float) -> None:
        streams = [c.topic for c in connections if not is_latched(qos_of_bag_connection(c))]
        deadline = time.monotonic() + timeout_s
        while streams and time.monotonic() < deadline:
            if all(self._publishers[t].get_subscription_count() > 0 for t in streams):
                return
            time.sleep(0.05)
