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
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from vbs_bringup.bag.msgtypes import message_class
from vbs_bringup.bag.qos import QosProfile, adapt_offers
from vbs_bringup.bag.schema import SchemaError
from vbs_bringup.bag.selection import TopicFilter, resolve_topic
from vbs_bringup.bag.writer import BagWriteError, BagWriter, WriterOptions
from vbs_sim import topics as graph_topics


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
    def __init__(self) -> None:
        super().__init__("recorder")

        def param(name, default, description):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=description)).value

        output = param("output", "", "bag folder to create (must not exist or be empty)")
        namespace = param("namespace", "", "record only topics under this namespace (and "
                          "global_topics); empty = the whole graph")
        global_topics = param("global_topics", [graph_topics.CLOCK, graph_topics.DIAGNOSTICS],
                              "absolute topics recorded besides the namespace")
        topic_list = param("topics", [""], "explicit topic list (relative names resolve in "
                           "namespace); empty = all")
        include_regex = param("include_regex", ".*", "record topics that fully match this")
        exclude_regex = param("exclude_regex", "", "skip topics that fully match this")
        include_hidden = param("include_hidden", False, "record hidden topics (any '_' token)")
        include_actions = param("include_action_topics", True,
                                "record <action>/_action/feedback and status")
        chunk_size = param("chunk_size_bytes", WriterOptions.chunk_size_bytes,
                           "[bytes] MCAP chunk size (small: little is lost on a crash)")
        flush_period = param("flush_period_s", WriterOptions.flush_period_s,
                             "[s] close the open chunk at least this often (wall time)")
        max_size = param("max_bag_size_bytes", 0, "[bytes] split into a new .mcap beyond "
                         "this; 0 = never")
        compression = param("compression", "", "chunk compression: '', 'lz4' or 'zstd'")
        self._discovery_period_s = param("discovery_period_s", 0.2,
                                         "[s] how often the graph is polled for new topics")
        self.drain_quiet_s = param("drain_quiet_s", 0.3, "[s] on shutdown, keep taking queued "
                                   "messages until none arrived for this long")
        self.drain_timeout_s = param("drain_timeout_s", 5.0, "[s] upper bound of that drain")
        self._queue_depth = param("queue_depth", 1000, "subscription history depth [messages]; "
                                  "deep, so bursts wait in the queue instead of being dropped")

        if not output:
            raise ValueError("parameter 'output' (the bag folder to write) is required")
        if self._discovery_period_s <= 0:
            raise ValueError(f"parameter 'discovery_period_s' must be > 0 [s], got "
                             f"{self._discovery_period_s}")
        if self._queue_depth < 1:
            raise ValueError(f"parameter 'queue_depth' must be >= 1, got {self._queue_depth}")
        explicit = tuple(resolve_topic(t, namespace) for t in topic_list if t)
        self._namespace = namespace.rstrip("/")
        self._global_topics = set(global_topics)
        self._filter = TopicFilter(include_regex=include_regex, exclude_regex=exclude_regex,
                                   topics=explicit, include_hidden=include_hidden,
                                   include_action_topics=include_actions)
        self._writer = BagWriter(output, WriterOptions(
            chunk_size_bytes=chunk_size, flush_period_s=flush_period,
            max_file_size_bytes=max_size, compression=compression))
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
        self.get_logger().info(f"recorder ready: writing {self._writer.path}")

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


def drain(node: RecorderNode, executor) -> None:
    """Take what is still queued in the subscriptions before the bag is closed."""
    quiet_since = time.monotonic()
    deadline = quiet_since + node.drain_timeout_s
    last = sum(node.received.values())
    while time.monotonic() < deadline and time.monotonic() - quiet_since < node.drain_quiet_s:
        executor.spin_once(timeout_sec=0.02)
        now = sum(node.received.values())
        if now != last:
            last, quiet_since = now, time.monotonic()


def main(args: list[str] | None = None) -> None:
    # Our own SIGINT/SIGTERM handling: rclpy's would shut the context down at once and the
    # messages still queued in the subscriptions would be lost; here they are drained first.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    executor = SingleThreadedExecutor()
    try:
        node = RecorderNode()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        drain(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, BagWriteError) as exc:  # bad parameters: say which, no traceback
        print(f"recorder: {exc}", file=sys.stderr)
        sys.exit(2)
    finally:
        if node is not None:
            print(node.close(), flush=True)
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
