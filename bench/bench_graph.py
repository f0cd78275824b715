"""Graph benchmarks (issue 4), printed as ratios to baselines measured in the same run:

1. Simulated-time speed: wall time of a mission through the real graph (separate node
   processes over DDS, lockstep) vs the same mission's simulated duration (real-time
   factor), and vs the in-process closed loop (vbs_bringup.closed_loop: same plant,
   estimator, controller and allocator code, no ROS) as the baseline.
2. Real-time latency: from a telemetry frame (the pressure sample) leaving the plant to the
   pump command that answers it (driver -> controller -> driver), median and p99, measured
   by one probe process on one clock; baseline: a one-hop DDS echo between two processes.

    .venv/bin/python bench/bench_graph.py [--mission default_dive] [--latency-s 20]
Results also go to bench/results/graph.json.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from vbs_bringup.closed_loop import Scenario, run_scenario
from vbs_bringup.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def run_mission(mission: str, domain: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.monotonic()
        out = subprocess.run([sys.executable, "-m", "vbs_bringup.launcher", "--mission", mission,
                              "--sim-time", "--runs-dir", tmp, "--run-name", "bench",
                              "--domain-id", str(domain)], capture_output=True, text=True,
                             cwd=ROOT)
        wall = time.monotonic() - t0
        if out.returncode != 0:
            raise SystemExit(f"mission failed:\n{out.stdout[-3000:]}{out.stderr[-2000:]}")
        summary = json.loads((Path(tmp) / "bench" / "summary.json").read_text())
    return {"wall_s": wall, "sim_s": summary["sim_time_s"],
            "graph_wall_s": summary["wall_time_s"]}


def in_process_baseline(mission: str) -> dict:
    """The same legs through vbs_bringup.closed_loop, in this process (each leg from rest at
    the previous goal: the same work per simulated second as the graph)."""
    m = load_mission(mission)
    t0 = time.monotonic()
    sim_s, start = 0.0, 0.0
    for i, leg in enumerate(m.legs):
        run = run_scenario(Scenario(f"leg{i}", start, leg.depth_m, hold_s=leg.hold_s))
        sim_s += float(run.t_s[-1] - run.t_s[0])
        start = leg.depth_m
    return {"wall_s": time.monotonic() - t0, "sim_s": sim_s}


PROBE = r'''
import sys, time, rclpy
from vbs_interfaces.msg import UnoTelemetry, PumpCommand
from std_msgs.msg import Header
rclpy.init()
node = rclpy.create_node("latency_probe")
sent, answered = {}, {}
key = lambda h: (h.stamp.sec, h.stamp.nanosec)
node.create_subscription(UnoTelemetry, "/vbs/uno/telemetry",
                         lambda m: sent.setdefault(key(m.header), time.monotonic()), 100)
node.create_subscription(PumpCommand, "/vbs/pump/command",
                         lambda m: answered.setdefault(key(m.header), time.monotonic()), 100)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.01)
lat = [answered[k] - t for k, t in sent.items() if k in answered]
print(" ".join(f"{x:.6f}" for x in lat))
'''

ECHO = r'''
import sys, time, rclpy
from std_msgs.msg import Header
rclpy.init()
node = rclpy.create_node("echo_" + sys.argv[1])
if sys.argv[1] == "server":
    pub = node.create_publisher(Header, "/bench/pong", 100)
    node.create_subscription(Header, "/bench/ping", pub.publish, 100)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
else:
    pub = node.create_publisher(Header, "/bench/ping", 100)
    sent, lat = {}, []
    node.create_subscription(Header, "/bench/pong",
        lambda m: lat.append(time.monotonic() - sent[m.frame_id]), 100)
    while node.count_subscribers("/bench/ping") == 0 or node.count_publishers("/bench/pong") == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    for i in range(int(sys.argv[2])):
        sent[str(i)] = time.monotonic()
        pub.publish(Header(frame_id=str(i)))
        end = time.monotonic() + 0.1
        while time.monotonic() < end and len(lat) <= i:
            rclpy.spin_once(node, timeout_sec=0.01)
    print(" ".join(f"{x / 2:.6f}" for x in lat))   # one hop = half the round trip
'''


def latency(seconds: float, domain: int) -> np.ndarray:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    with tempfile.TemporaryDirectory() as tmp:
        graph = subprocess.Popen([sys.executable, "-m", "vbs_bringup.launcher", "--real-time",
                                  "--nodes", "plant,driver,depth_controller", "--runs-dir", tmp,
                                  "--run-name", "latency", "--no-summary",
                                  "-p", "depth_controller.strategy:=cascaded_pid"],
                                 cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            time.sleep(6.0)   # discovery
            out = subprocess.run([sys.executable, "-c", PROBE, str(seconds)], env=env,
                                 capture_output=True, text=True, check=True)
        finally:
            os.killpg(graph.pid, 2)
            graph.wait(timeout=30)
    return np.array([float(x) for x in out.stdout.strip().splitlines()[-1].split()])


def echo_latency(n: int, domain: int) -> np.ndarray:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    server = subprocess.Popen([sys.executable, "-c", ECHO, "server"], env=env,
                              start_new_session=True)
    try:
        out = subprocess.run([sys.executable, "-c", ECHO, "client", str(n)], env=env,
                             capture_output=True, text=True, check=True, timeout=120)
    finally:
        server.send_signal(2)
        server.wait(timeout=10)
    return np.array([float(x) for x in out.stdout.strip().splitlines()[-1].split()])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--mission", default="default_dive")
    p.add_argument("--latency-s", type=float, default=20.0)
    args = p.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = int(os.environ.get("ROS_DOMAIN_ID", "77"))
    results = {}

    base = in_process_baseline(args.mission)
    graph = run_mission(args.mission, domain)
    results["sim_time"] = {"mission": args.mission, "graph": graph, "in_process": base}
    print(f"mission {args.mission}: {graph['sim_s']:.0f} s simulated")
    print(f"  graph (5 processes, DDS, lockstep): {graph['graph_wall_s']:.1f} s wall -> "
          f"x{graph['sim_s'] / graph['graph_wall_s']:.1f} real time "
          f"({graph['wall_s']:.1f} s with start-up and summary)")
    print(f"  in-process closed loop (baseline):  {base['wall_s']:.1f} s wall -> "
          f"x{base['sim_s'] / base['wall_s']:.0f} real time")
    print(f"  ratio graph / in-process wall time: {graph['graph_wall_s'] / base['wall_s']:.1f}")

    lat = latency(args.latency_s, domain)
    hop = echo_latency(500, domain)
    med, p99 = np.median(lat) * 1e3, np.percentile(lat, 99) * 1e3
    hmed, hp99 = np.median(hop) * 1e3, np.percentile(hop, 99) * 1e3
    results["latency_ms"] = {"samples": len(lat), "median": med, "p99": p99,
                             "one_hop_median": hmed, "one_hop_p99": hp99}
    print(f"real-time latency telemetry -> pump command ({len(lat)} frames, 4 DDS hops): "
          f"median {med:.2f} ms, p99 {p99:.2f} ms")
    print(f"  one-hop DDS echo (baseline, {len(hop)} msgs): median {hmed:.2f} ms, "
          f"p99 {hp99:.2f} ms; ratio of medians {med / hmed:.1f}")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "graph.json").write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
