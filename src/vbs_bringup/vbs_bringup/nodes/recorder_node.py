"""Recorder node: every topic of the graph into a rosbag2-compatible MCAP bag.

It polls the graph (``get_topic_names_and_types``), subscribes raw (``raw=True``: the CDR
bytes as received) to each selected topic with a QoS that connects to all its publishers
(reliable / transient_local only when every publisher offers it, as rosbag2 does), and writes
each message with the receive time on the node's clock (simulated time with
``use_sim_time``) as log and publish time, through :mod:`vbs_bringup.bag.writer`. SIGINT and
SIGTERM close the bag cleanly (summary, indexes, metadata.yaml).

    python -m vbs_bringup.nodes.recorder_node --ros-args -p output:=runs/x/bag \
        -p namespace:=/vbs -p use_sim_time:=true
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from functools import partial

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from vbs_sim.nodes.common import declare_parameters, run_node

from vbs_bringup.bag.msgtypes import message_class
from vbs_bringup.bag.qos import QosProfile, adapt_offers
from vbs_bringup.bag.schema import SchemaError
from vbs_bringup.bag.selection import TopicFilter, resolve_topic
from vbs_bringup.bag.writer import BagWriteError, BagWriter, WriterOptions
from vbs_bringup.nodes import recorder_params
from vbs_sim import topics


def qos_from_rclpy(q: QoSProfile) -> QosProfile:
    """rclpy's QoSProfile (as discovered for a publisher) -> the bag's QosProfile."""
    return QosProfile(
        history=q.history.name.lower(), depth=q.depth,
        reliability=q.reliability.name.lower(), durability=q.durability.name.lower(),
        deadline_ns=q.deadline.nanoseconds, lifespan_ns=q.lifespan.nanoseconds,
        liveliness=q.liveliness.name.lower(),
        liveliness_lease_duration_ns=q.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions)


def qos_to_rclpy(q: QosProfile) -> QoSProfile:
    """The bag's QosProfile (reliability/durability/history/depth) -> rclpy QoSProfile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if q.history == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=max(1, q.depth),
        reliability=ReliabilityPolicy[q.reliability.upper()],
        durability=DurabilityPolicy[q.durability.upper()])


class RecorderNode(Node):
    NODE_NAME = topics.RECORDER_NODE

    def __init__(self) -> None:
        super().__init__(self.NODE_NAME)
        p = declare_parameters(self, recorder_params.PARAMETERS, recorder_params.CHECKS)
        output, namespace = p["output"], p["namespace"]
        self._discovery_period_s = p["discovery_period_s"]
        self.drain_quiet_s, self.drain_timeout_s = p["drain_quiet_s"], p["drain_timeout_s"]
        self._queue_depth = p["queue_depth"]
        flush_period = p["flush_period_s"]
        explicit = tuple(resolve_topic(t, namespace) for t in p["topics"] if t)
        self._namespace = namespace.rstrip("/")
        self._global_topics = set(p["global_topics"])
        self._filter = TopicFilter(include_regex=p["include_regex"],
                                   exclude_regex=p["exclude_regex"], topics=explicit,
                                   include_hidden=p["include_hidden"])
        self._writer = BagWriter(output, WriterOptions(
            chunk_size_bytes=p["chunk_size_bytes"], flush_period_s=flush_period,
            max_file_size_bytes=p["max_bag_size_bytes"], compression=p["compression"]),
            resume=p["resume"])
        for report in self._writer.repairs:
            self.get_logger().warning(f"resumed bag: {report.describe()}")
        self._topic_subs: dict[str, object] = {}
        self._skipped: set[str] = set()
        self.received: dict[str, int] = {}
        self.written: dict[str, int] = {}
        self.errors: dict[str, str] = {}
        self._closed = False

        steady = Clock(clock_type=ClockType.STEADY_TIME)  # keeps running when sim time stalls
        self.create_timer(self._discovery_period_s, self._discover, clock=steady)
        if flush_period > 0:
            self.create_timer(flush_period, self._writer.flush_if_due, clock=steady)
        self._discover()
        self.get_logger().info(f"recorder ready: writing {self._writer.files[-1]}")

    # -- discovery ---------------------------------------------------------------------------
    def _wanted(self, topic: str) -> bool:
        if self._namespace and not (topic.startswith(self._namespace + "/")
                                    or topic in self._global_topics):
            return False
        return self._filter.matches(topic)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._topic_subs or topic in self._skipped or not self._wanted(topic):
                continue
            if len(types) != 1:
                self._skip(topic, f"has {len(types)} types ({', '.join(types)}); rosbag2 "
                           "records a topic of one type only")
                continue
            offers = [qos_from_rclpy(i.qos_profile)
                      for i in self.get_publishers_info_by_topic(topic)]
            if not offers:
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            self._subscribe(topic, types[0], offers)

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.get_logger().warning(f"not recording {topic}: {reason}")

    def _subscribe(self, topic: str, type_name: str, offers: list[QosProfile]) -> None:
        try:
            msg_class = message_class(type_name)
            self._writer.add_topic(topic, type_name, qos_profiles=offers)
        except SchemaError as exc:
            self._skip(topic, str(exc))
            return
        qos = adapt_offers(offers, self._queue_depth)
        self.received[topic] = 0
        self.written[topic] = 0
        self._topic_subs[topic] = self.create_subscription(
            msg_class, topic, partial(self._on_message, topic),
            qos_to_rclpy(qos), raw=True)
        self.get_logger().info(f"recording {topic} [{type_name}] {qos.reliability}/"
                               f"{qos.durability} from {len(offers)} publisher(s)")

    # -- messages ----------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        self.received[topic] += 1
        t_ns = self.get_clock().now().nanoseconds  # receive time, sim time when use_sim_time
        try:
            self._writer.write(topic, data, t_ns, t_ns,
                               sequence=info.get("publication_sequence_number") or 0)
        except Exception as exc:  # a lost message is counted and reported, never silent
            if topic not in self.errors:
                self.get_logger().error(f"cannot write a message of {topic}: {exc}")
            self.errors[topic] = str(exc)
            return
        self.written[topic] += 1

    # -- shutdown ----------------------------------------------------------------------------
    def close(self) -> str:
        """Close the bag and return the summary line (received vs written per the whole bag)."""
        if self._closed:
            return ""
        self._closed = True
        for sub in self._topic_subs.values():
            self.destroy_subscription(sub)
        self._writer.close()
        received, written = sum(self.received.values()), sum(self.written.values())
        dropped = {t: self.received[t] - self.written[t] for t in self.received
                   if self.received[t] != self.written[t]}
        summary = (f"recorder closed {self._writer.path}: {written} messages on "
                   f"{len(self._topic_subs)} topics (received {received}, written {written},"
                   f" dropped {received - written}"
                   + (f": {dropped}" if dropped else "") + ")")
        return summary


    # -- run until SIGINT/SIGTERM ----------------------------------------------------------
    def run(self, executor) -> int:
        """Record until SIGINT/SIGTERM, then take what is still queued before the bag is
        closed (rclpy's own handlers would shut the context down at once and lose it)."""
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        executor.add_node(self)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        self.drain(executor)
        return 0

    def drain(self, executor) -> None:
        """Take what is still queued in the subscriptions before the bag is closed."""
        quiet_since = time.monotonic()
        deadline = quiet_since + self.drain_timeout_s
        last = sum(self.received.values())
        while (time.monotonic() < deadline
               and time.monotonic() - quiet_since < self.drain_quiet_s):
            executor.spin_once(timeout_sec=0.02)
            now = sum(self.received.values())
            if now != last:
                last, quiet_since = now, time.monotonic()

    def destroy_node(self) -> None:
        summary = self.close()
        if summary:
            print(summary, flush=True)
        super().destroy_node()


def main() -> int:
    return run_node(RecorderNode, errors=(BagWriteError,), rclpy_signal_handlers=False)


if __name__ == "__main__":
    sys.exit(main())
