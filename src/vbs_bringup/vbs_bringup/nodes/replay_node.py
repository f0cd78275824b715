"""Replay node: republish a bag's topics into a live graph (``ros2 bag play`` without ROS's
rosbag2): original types and QoS, at the original speed, a scaled rate or as fast as
possible, ``/clock`` from the bag, topic selection and remapping, start offset and loop.

    python -m vbs_bringup.nodes.replay_node --ros-args -p bag:=runs/x/bag -p rate:=2.0 \
        -p publish_clock:=true -p remap:="['/vbs/depth:=/other/depth']"
"""
from __future__ import annotations

import sys
import time

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from vbs_bringup.bag.msgtypes import message_class
from vbs_bringup.bag.playback import PlaybackOptions, schedule
from vbs_bringup.bag.qos import adapt_offers
from vbs_bringup.bag.reader import BagError, open_bag
from vbs_bringup.bag.schema import SchemaError
from vbs_bringup.bag.selection import TopicFilter, parse_remaps
from vbs_bringup.nodes.recorder_node import qos_to_rclpy

CLOCK_TOPIC = "/clock"


class ReplayNode(Node):
    def __init__(self) -> None:
        super().__init__("replay")

        def param(name, default, description):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=description)).value

        bag_path = param("bag", "", "bag folder, .mcap file or run folder to replay")
        rate = param("rate", 1.0, "playback speed factor; 0 = as fast as possible")
        start_offset = param("start_offset_s", 0.0, "[s] of bag time to skip at the start")
        loop = param("loop", False, "start again at the end")
        topic_list = param("topics", [""], "replay only these topics; empty = all")
        include_regex = param("include_regex", ".*", "replay topics that fully match this")
        exclude_regex = param("exclude_regex", "", "skip topics that fully match this")
        remaps = param("remap", [""], "renames 'from:=to' applied on publishing")
        self.clock_enabled = param("publish_clock", False, "publish /clock from the bag time "
                                   "(the recorded /clock topic is then not replayed)")
        self.clock_period_s = 1.0 / param("clock_rate_hz", 100.0,
                                          "[Hz] /clock publish rate between messages")
        self.wait_for_subscribers_s = param(
            "wait_for_subscribers_s", 0.0,
            "[s] wait up to this long for every publisher to match a subscriber first")
        depth = param("queue_depth", 1000, "publisher history depth [messages]")
        self.linger_s = param("linger_s", 0.5, "[s] keep the publishers after the last "
                              "message so reliable deliveries complete")

        if not bag_path:
            raise ValueError("parameter 'bag' (the bag to replay) is required")
        self.options = PlaybackOptions(rate=rate, start_offset_s=start_offset, loop=loop)
        self.remap = parse_remaps(remaps)
        self.bag = open_bag(bag_path)
        topic_filter = TopicFilter(include_regex=include_regex, exclude_regex=exclude_regex,
                                   topics=tuple(t for t in topic_list if t),
                                   include_hidden=True, include_action_topics=True)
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
        self.get_logger().info(
            f"replay ready: {self.bag.path} ({len(self.selected)} topics, "
            f"{sum(self.bag.topics[t].message_count for t in self.selected)} messages, "
            f"{self.bag.duration_s:.3f} s) rate {rate}")

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.wait_for_subscribers_s
        pubs = list(self.publishers_by_topic.values())
        while time.monotonic() < deadline and rclpy.ok():
            if all(p.get_subscription_count() > 0 for p in pubs):
                time.sleep(0.2)  # the subscriber side completes its match a little later
                return
            time.sleep(0.02)
        waiting = [t for t, p in self.publishers_by_topic.items() if p.get_subscription_count() == 0]
        if waiting:
            self.get_logger().warning(f"starting with no subscriber on {', '.join(waiting)}")

    def _publish_clock_time(self, t_ns: int) -> None:
        if self.clock_pub is not None:
            sec, nanosec = divmod(t_ns, 1_000_000_000)
            self.clock_pub.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))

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
            self.publishers_by_topic[item.message.topic].publish(item.message.data)
            self.published += 1
        self.get_logger().info(f"replay done: published {self.published} messages")
        return self.published


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = ReplayNode()
        node.play()
        time.sleep(node.linger_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, BagError, SchemaError) as exc:
        print(f"replay: {exc}", file=sys.stderr)
        sys.exit(2)
    finally:
        if node is not None:
            node.bag.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
