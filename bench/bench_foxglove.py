"""Foxglove node forwarding rate: a publisher offers PoseWithCovarianceStamped (the size of
/vbs/depth) at a fixed rate, the foxglove node forwards it, a plain websocket client counts
the frames. Prints offered vs forwarded rate and the share that arrived.

    .venv/bin/python bench/bench_foxglove.py [--rates 500,2000,5000] [--seconds 5]
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from foxglove_client import FoxgloveClient  # noqa: E402

NS = "/fxbench"
TOPIC = f"{NS}/depth"


def run(rate_hz: float, seconds: float) -> tuple[int, int, float, float]:
    """(published, received by the client, publishing wall seconds, until the last frame)."""
    node = subprocess.Popen([sys.executable, "-m", "vbs_bringup.nodes.foxglove_node",
                             "--ros-args", "-r", f"__ns:={NS}", "-p", "port:=0",
                             "-p", "queue_depth:=1000"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    port = None
    for line in node.stdout:
        if m := re.search(r"serving ws://127\.0\.0\.1:(\d+)", line):
            port = m.group(1)
            break
    threading.Thread(target=lambda: [None for _ in node.stdout], daemon=True).start()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    pub_node = rclpy.create_node("fxbench_publisher", context=ctx)
    pub = pub_node.create_publisher(PoseWithCovarianceStamped, TOPIC, 1000)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(pub_node)
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    try:
        assert client.wait_for(lambda: TOPIC in client.channels, 30), "not advertised"
        client.subscribe(TOPIC)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)
        msg = PoseWithCovarianceStamped()
        n, period = int(rate_hz * seconds), 1.0 / rate_hz
        t0 = time.monotonic()
        for i in range(n):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i, 1000)
            pub.publish(msg)
            lag = t0 + (i + 1) * period - time.monotonic()
            if lag > 0:
                time.sleep(lag)
        published_s = time.monotonic() - t0
        client.wait_for(lambda: len(client.frames.get(TOPIC, [])) >= n, 5.0)
        frames = client.frames.get(TOPIC, [])
        return n, len(frames), published_s, time.monotonic() - t0
    finally:
        client.close()
        node.terminate()
        node.wait(10)
        executor.shutdown()
        pub_node.destroy_node()
        rclpy.shutdown(context=ctx)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="500,2000,5000", help="offered rates [Hz], comma-separated")
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"{'asked Hz':>9} {'pub Hz':>7} {'published':>10} {'forwarded':>10} {'share':>7}")
    for rate in (float(r) for r in args.rates.split(",")):
        n, got, pub_s, _ = run(rate, args.seconds)
        print(f"{rate:9.0f} {n / pub_s:7.0f} {n:10d} {got:10d} {got / n:7.1%}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
