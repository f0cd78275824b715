"""Recorder throughput against the raw ``mcap`` writer as a baseline, in one process.

1. raw mcap Writer: N pre-serialized messages -> msgs/s (the ceiling of any MCAP recorder)
2. vbs_bringup BagWriter.write on the same messages -> msgs/s and the ratio to (1)
3. the RecorderNode (rclpy, raw subscriptions, SingleThreadedExecutor) in this process,
   fed by tests/peers/bag_publisher.py in another process over DDS -> msgs/s recorded,
   messages lost, and the ratio to (1)

    ROS_DOMAIN_ID=43 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python bench/bench_recorder.py
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.typesys import Stores, get_typestore
from vbs_bringup.bag.schema import message_definition
from vbs_bringup.bag.writer import BagWriter, WriterOptions
from vbs_bringup.nodes.recorder_node import RecorderNode

ROOT = Path(__file__).resolve().parents[1]
STORE = get_typestore(Stores.ROS2_JAZZY)


def _messages(n: int) -> list[bytes]:
    T = STORE.types
    out = []
    for i in range(n):
        header = T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](i, 0), "vbs")
        out.append(bytes(STORE.serialize_cdr(T["sensor_msgs/msg/FluidPressure"](
            header, 1e5 + i, 1.0), "sensor_msgs/msg/FluidPressure")))
    return out


def bench_raw_mcap(data: list[bytes], folder: Path) -> float:
    definition = message_definition("sensor_msgs/msg/FluidPressure")
    with open(folder / "raw.mcap", "wb") as f:
        w = McapWriter(f, chunk_size=WriterOptions.chunk_size_bytes,
                       compression=CompressionType.NONE)
        w.start(profile="ros2", library="bench")
        sid = w.register_schema(definition.type_name, definition.encoding,
                                definition.text.encode())
        cid = w.register_channel("/p", "cdr", sid, {})
        t0 = time.perf_counter()
        for i, d in enumerate(data):
            w.add_message(cid, i, d, i)
        w.finish()
        return len(data) / (time.perf_counter() - t0)


def bench_bag_writer(data: list[bytes], folder: Path) -> float:
    with BagWriter(folder / "bag") as w:
        w.add_topic("/p", "sensor_msgs/msg/FluidPressure")
        t0 = time.perf_counter()
        for i, d in enumerate(data):
            w.write("/p", d, i)
    return len(data) / (time.perf_counter() - t0)


def bench_recorder_node(folder: Path, count: int, rate_hz: float) -> tuple[float, int, int]:
    rclpy.init(args=["--ros-args", "-p", f"output:={folder / 'rec'}", "-p", "namespace:=/vbs"])
    node = RecorderNode()
    pub = subprocess.Popen([sys.executable, str(ROOT / "tests/peers/bag_publisher.py"),
                            "--count", str(count), "--rate-hz", str(rate_hz), "--linger-s", "3"],
                           stdout=subprocess.PIPE, text=True, env={**os.environ})
    first = last = None
    expected = 3 * count
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and pub.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.05)
            n = sum(node.written.get(f"/vbs/{k}", 0)
                    for k in ("pressure", "tank", "depth_setpoint"))
            if n and first is None:
                first = (time.perf_counter(), n)
            if n:
                last = (time.perf_counter(), n)
            if n >= expected:
                break
    finally:
        pub.terminate()
        pub.wait()
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    got = last[1] if last else 0
    rate = (last[1] - first[1]) / (last[0] - first[0]) if last and last[0] > first[0] else 0.0
    return rate, got, expected


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--messages", type=int, default=50_000)
    ap.add_argument("--node-count", type=int, default=3000, help="per topic, 3 topics")
    ap.add_argument("--node-rate-hz", type=float, default=1000.0, help="per topic")
    a = ap.parse_args()
    data = _messages(a.messages)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        raw = bench_raw_mcap(data, folder)
        ours = bench_bag_writer(data, folder)
        print(f"raw mcap writer      : {raw:10.0f} msgs/s")
        print(f"BagWriter            : {ours:10.0f} msgs/s  ratio {ours / raw:.2f}")
        node_rate, got, expected = bench_recorder_node(folder, a.node_count, a.node_rate_hz)
        print(f"RecorderNode (DDS)   : {node_rate:10.0f} msgs/s  ratio {node_rate / raw:.3f}"
              f"  ({got}/{expected} messages of a {3 * a.node_rate_hz:.0f} msgs/s offer)")


if __name__ == "__main__":
    main()
