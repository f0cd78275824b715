"""Replay node: republish a bag's topics into a live graph (``ros2 bag play`` without ROS's
rosbag2): original types and QoS, at the original speed, a scaled rate or as fast as
possible, ``/clock`` from the bag, topic selection and remapping, start offset and loop.
A reliable topic waits for its subscribers' acknowledgements (``ros2 bag play
--wait-for-all-acked``) after half a history of messages and at the end, so a fast replay
into a slow subscriber loses nothing.

    python -m vbs_bringup.nodes.replay_node --ros-args -p bag:=runs/x/bag -p rate:=2.0 \
        -p publish_clock:=true -p remap:="['/vbs/depth:=/other/depth']"
"""
from __future__ import annotations

import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from vbs_sim.nodes.common import declare_parameters, ns_to_stamp, run_node

from vbs_bringup.bag.msgtypes import message_class
from vbs_bringup.bag.playback import PlaybackOptions, schedule
from vbs_bringup.bag.qos import adapt_offers
from vbs_bringup.bag.reader import BagError, open_bag
from vbs_bringup.bag.schema import SchemaError
from vbs_bringup.bag.selection import TopicFilter, parse_remaps
from vbs_bringup.nodes import replay_params
from vbs_bringup.nodes.recorder_node import qos_to_rclpy

CLOCK_TOPIC = "/clock"
MATCH_SETTLE_S = 1.0   # [s, wall] after every publisher has a subscriber, before playing
ACK_TIMEOUT_S = 10.0   # [s, wall] for the subscribers to acknowledge a reliable topic's burst


class ReplayNode(Node):
    NODE_NAME = "replay"

    def __init__(self) -> None:
        super().__init__(self.NODE_NAME)
        p = declare_parameters(self, replay_params.PARAMETERS, replay_params.CHECKS)
        self.clock_enabled = p["publish_clock"]
        self.clock_period_s = 1.0 / p["clock_rate_hz"]
        self.wait_for_subscribers_s = p["wait_for_subscribers_s"]
        self.linger_s = p["linger_s"]
        rate, depth = p["rate"], p["queue_depth"]
        self.options = PlaybackOptions(rate=rate, start_offset_s=p["start_offset_s"],
                                       loop=p["loop"])
        self.remap = parse_remaps(p["remap"])
        self.bag = open_bag(p["bag"])
        topic_filter = TopicFilter(include_regex=p["include_regex"],
                                   exclude_regex=p["exclude_regex"],
                                   topics=tuple(t for t in p["topics"] if t),
                                   include_hidden=True)
        self.selected = [t for t in sorted(self.bag.topics) if topic_filter.matches(t)
                         and not (self.clock_enabled and t == CLOCK_TOPIC)]
        if not self.selected:
            raise ValueError(f"no topic of {self.bag.path} is selected by topics/include_regex/"
                             f"exclude_regex (it has {', '.join(sorted(self.bag.topics))})")
        self.publishers_by_topic = {}
        for topic in self.selected:
            info = self.bag.topics[topic]
            qos = qos_to_rclpy(adapt_offers(info.qos_profiles, depth))
            self.publishers_by_topic[topic] = self.create_publisher(
                message_class(info.type_name), self.remap.get(topic, topic), qos)
        self.clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE)) if self.clock_enabled else None)
        self.published = 0
        self.queue_depth = depth
        self._unacked: dict[str, int] = {}   # messages published since the last ack wait
        self.get_logger().info(
            f"replay ready: {self.bag.path} ({len(self.selected)} topics, "
            f"{sum(self.bag.topics[t].message_count for t in self.selected)} messages, "
            f"{self.bag.duration_s:.3f} s) rate {rate}")

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.wait_for_subscribers_s
        pubs = list(self.publishers_by_topic.values())
        while time.monotonic() < deadline and rclpy.ok():
            if all(p.get_subscription_count() > 0 for p in pubs):
                # the subscriber's side of the match completes later, and a volatile reader
                # skips what was written before it matched (seen: 256 of 300 lost with 0.2 s
                # on a loaded machine)
                time.sleep(MATCH_SETTLE_S)
                return
            time.sleep(0.02)
        waiting = [t for t, p in self.publishers_by_topic.items() if p.get_subscription_count() == 0]
        if waiting:
            self.get_logger().warning(f"starting with no subscriber on {', '.join(waiting)}")

    def _publish_clock_time(self, t_ns: int) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=ns_to_stamp(t_ns)))

    def run(self, executor) -> int:
        """Play the bag, keep the publishers ``linger_s`` longer; 2 if the bag breaks."""
        try:
            self.play()
        except (BagError, SchemaError) as exc:
            print(f"[{self.NODE_NAME}] {exc}", file=sys.stderr, flush=True)
            return 2
        time.sleep(self.linger_s)
        return 0

    def destroy_node(self) -> None:
        bag = getattr(self, "bag", None)
        if bag is not None:
            bag.close()
        super().destroy_node()

    def play(self) -> int:
        """Publish the selected messages on schedule; returns how many were published."""
        if self.wait_for_subscribers_s > 0:
            self._wait_for_subscribers()
        bag, selected = self.bag, self.selected

        class Passes:  # re-read the bag on every loop pass
            def __iter__(self):
                return bag.messages(selected)

        wall0 = time.monotonic()
        pass_seen = 0
        first_ns = bag.start_ns + int(self.options.start_offset_s * 1e9)
        last_clock = 0.0
        for item in schedule(Passes(), bag.start_ns, self.options):
            if not rclpy.ok():
                break
            if item.pass_index != pass_seen:
                pass_seen, wall0 = item.pass_index, time.monotonic()
            due = wall0 + item.wall_offset_s
            while self.options.rate > 0:
                now = time.monotonic()
                if now >= due:
                    break
                if self.clock_pub is not None and now - last_clock >= self.clock_period_s:
                    self._publish_clock_time(first_ns + int((now - wall0) * self.options.rate * 1e9))
                    last_clock = now
                time.sleep(min(due - now, self.clock_period_s))
            self._publish_clock_time(item.message.log_time_ns)
            self._publish(item.message.topic, item.message.data)
        self._wait_for_acks(list(self.publishers_by_topic))
        self.get_logger().info(f"replay done: published {self.published} messages")
        return self.published

    def _publish(self, topic: str, data: bytes) -> None:
        """Publish one message. A reliable topic never outruns its subscribers: after half a
        history of unacknowledged messages (as fast as possible, a slow subscriber) it waits
        for their acknowledgements, so keep_last never overwrites what was not delivered."""
        self.publishers_by_topic[topic].publish(data)
        self.published += 1
        n = self._unacked.get(topic, 0) + 1
        self._unacked[topic] = n
        if n >= max(1, self.queue_depth // 2):
            self._wait_for_acks([topic])

    def _wait_for_acks(self, topics: list[str]) -> None:
        for topic in topics:
            if self._unacked.pop(topic, 0) and not self.publishers_by_topic[topic] \
                    .wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
                self.get_logger().warning(f"{topic}: not acknowledged by every subscriber "
                                          f"within {ACK_TIMEOUT_S:g} s (messages may be lost)")


def main() -> int:
    return run_node(ReplayNode, errors=(BagError, SchemaError))


if __name__ == "__main__":
    sys.exit(main())
