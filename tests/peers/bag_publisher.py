"""A small publisher process for the recorder/replay tests.

Publishes --count messages on each of three topics at --rate-hz under --namespace (a
FluidPressure, a TankState and a Float64 whose contents encode the message index), one
transient_local String before anything else, a GoToDepth feedback message on the hidden
action topic and one message on a hidden non-action topic. It waits until --subscribers
subscriptions matched every topic before publishing the stream (messages published before
matching are lost by DDS), then prints "publisher done".
"""
import argparse
import time

import rclpy
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Float64, String
from vbs_interfaces.action._go_to_depth import GoToDepth_FeedbackMessage

from vbs_interfaces.msg import TankState

STREAMS = {"pressure": FluidPressure, "tank": TankState, "depth_setpoint": Float64}


def make(kind: str, i: int, stamp_ns: int):
    if kind == "depth_setpoint":
        return Float64(data=0.25 * i)
    msg = STREAMS[kind]()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    msg.header.frame_id = f"f{i}"
    if kind == "pressure":
        msg.fluid_pressure, msg.variance = 101325.0 + 10.0 * i, 4.0
    else:
        msg.water_mass_kg, msg.air_pressure_pa, msg.at_full_limit = 0.001 * i, 2e5 + i, i % 2 == 0
    return msg


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--namespace", default="/vbs")
    ap.add_argument("--count", type=int, default=300)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--subscribers", type=int, default=1)
    ap.add_argument("--reliable", type=int, default=1)
    ap.add_argument("--linger-s", type=float, default=30.0)
    ap.add_argument("--wait-hidden", action="store_true",
                    help="also wait for the hidden topics to match (a recorder with "
                         "include_hidden)")
    ap.add_argument("--clock", action="store_true",
                    help="publish /clock = index / rate before each message set")
    a = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("bag_publisher")
    ns = a.namespace
    latched = node.create_publisher(String, f"{ns}/latched", QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    latched.publish(String(data="latched before any subscriber"))
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE if a.reliable
                     else ReliabilityPolicy.BEST_EFFORT)
    pubs = {k: node.create_publisher(t, f"{ns}/{k}", qos) for k, t in STREAMS.items()}
    feedback = node.create_publisher(GoToDepth_FeedbackMessage,
                                     f"{ns}/go_to_depth/_action/feedback", 10)
    hidden = node.create_publisher(Float64, f"{ns}/_hidden", 10)
    clock = node.create_publisher(Clock, "/clock", 10) if a.clock else None
    print("publisher started", flush=True)
    everyone = list(pubs.values()) + ([feedback, hidden] if a.wait_hidden else [])
    while rclpy.ok() and min(p.get_subscription_count() for p in everyone) < a.subscribers:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.3)  # let the last matched reader finish its handshake
    fb = GoToDepth_FeedbackMessage()
    fb.goal_id.uuid = list(range(16))
    fb.feedback.current_depth_m, fb.feedback.phase = 12.5, "travel"
    feedback.publish(fb)
    hidden.publish(Float64(data=-1.0))
    period = 1.0 / a.rate_hz
    t0 = time.monotonic()
    for i in range(a.count):
        stamp = node.get_clock().now().nanoseconds
        if clock is not None:
            stamp = int(i * period * 1e9)
            sec, nanosec = divmod(stamp, 10**9)
            clock.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
        for kind, pub in pubs.items():
            pub.publish(make(kind, i, stamp))
        delay = t0 + (i + 1) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    print(f"publisher done {a.count}", flush=True)
    end = time.monotonic() + a.linger_s  # stay so reliable late deliveries can complete
    while rclpy.ok() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    try:
        main()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
