"""The whole graph end to end (issue 4): separate node processes over real DDS, a short
mission in simulated lockstep time, then the recorded MCAP read back with rosbags."""
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from vbs_bringup.mission import load_mission
from vbs_sim.profile import load_profile

from vbs_sim import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = topics.DEFAULT_NAMESPACE
GRAPH_TOPICS = {
    f"{NS}/{topics.PUMP_COMMAND}": "vbs_interfaces/msg/PumpCommand",
    f"{NS}/{topics.VALVE_COMMAND}": "vbs_interfaces/msg/ValveCommand",
    f"{NS}/{topics.UNO_TELEMETRY}": "vbs_interfaces/msg/UnoTelemetry",
    f"{NS}/{topics.PLANT_PRESSURE}": "sensor_msgs/msg/FluidPressure",
    f"{NS}/{topics.PLANT_STATE}": "vbs_interfaces/msg/VehicleState",
    f"{NS}/{topics.PLANT_TANK}": "vbs_interfaces/msg/TankState",
    f"{NS}/{topics.BALLAST_COMMAND}": "vbs_interfaces/msg/BallastCommand",
    f"{NS}/{topics.PRESSURE}": "sensor_msgs/msg/FluidPressure",
    f"{NS}/{topics.DEPTH}": "geometry_msgs/msg/PoseWithCovarianceStamped",
    f"{NS}/{topics.TANK}": "vbs_interfaces/msg/TankState",
    f"{NS}/{topics.ACTUATOR_STATE}": "vbs_interfaces/msg/ActuatorState",
    f"{NS}/{topics.CONTROLLER_STATUS}": "vbs_interfaces/msg/ControllerStatus",
    topics.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    topics.CLOCK: "rosgraph_msgs/msg/Clock",
}
MISSION = "short_test"
# Depth tolerance for "reached the goal": the mission's arrival band (0.5 m) — the
# controller must get inside it, measured on the plant's ground-truth depth.


def _launch(start_process, tmp_path, name, *extra, mission=MISSION):
    args = [sys.executable, "-m", "vbs_bringup.launcher", "--mission", mission, "--sim-time",
            "--runs-dir", str(tmp_path), "--run-name", name, *extra]
    return start_process(args, name=f"launch-{name}")


def _read_run(bag_dir: Path):
    with AnyReader([bag_dir]) as reader:
        conns = {c.topic: c for c in reader.connections}
        series: dict[str, list] = {t: [] for t in conns}
        for conn, t_ns, raw in reader.messages():
            series[conn.topic].append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return conns, series


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """One full launcher run shared by the assertions below."""
    from conftest import NodeProcess

    tmp = tmp_path_factory.mktemp("e2e")
    proc = NodeProcess([sys.executable, "-m", "vbs_bringup.launcher", "--mission", MISSION,
                        "--sim-time", "--runs-dir", str(tmp), "--run-name", "e2e"],
                       tmp / "launch.log")
    try:
        proc.proc.wait(timeout=400)
    finally:
        code = proc.stop()
    log = proc.output()
    run_dir = tmp / "e2e"
    return code, log, run_dir


def test_mission_completes_and_every_leg_succeeds(recorded_run):
    code, log, run_dir = recorded_run
    assert code == 0, log[-4000:]
    result = json.loads((run_dir / "mission.json").read_text())
    assert [leg["success"] for leg in result["legs"]] == [True] * 3, result


def test_every_graph_topic_recorded_with_full_schema(recorded_run):
    _, log, run_dir = recorded_run
    conns, series = _read_run(run_dir / "bag")
    for topic, msgtype in GRAPH_TOPICS.items():
        assert topic in conns, f"{topic} missing; recorded: {sorted(conns)}"
        assert conns[topic].msgtype == msgtype
        assert len(series[topic]) > 0
        msgdef = conns[topic].msgdef.data if hasattr(conns[topic].msgdef, "data") else \
            conns[topic].msgdef
        if msgtype != "rosgraph_msgs/msg/Clock":
            assert "MSG: std_msgs/Header" in msgdef, f"{topic}: schema lacks its dependencies"


def test_depth_reached_each_goal_within_tolerance(recorded_run):
    _, _, run_dir = recorded_run
    mission = load_mission(MISSION)
    _, series = _read_run(run_dir / "bag")
    depth = np.array([m.depth_m for _, m in series[f"{NS}/{topics.PLANT_STATE}"]])
    for leg in mission.legs:
        closest = np.min(np.abs(depth - leg.depth_m)) if leg.depth_m > 0 else depth.min()
        assert closest <= mission.tolerance_m, f"never within {mission.tolerance_m} m of " \
                                               f"{leg.depth_m} m"
    assert depth[-1] <= mission.tolerance_m, "surfaced at the end"


def test_pump_never_exceeded_its_limits(recorded_run):
    _, _, run_dir = recorded_run
    pump = load_profile("standalone_vbs").pump
    _, series = _read_run(run_dir / "bag")
    cmds = [m for _, m in series[f"{NS}/{topics.PUMP_COMMAND}"]]
    assert cmds
    for c in cmds:
        assert c.direction in (-1, 0, 1)
        if c.direction != 0:
            assert pump.min_voltage_v <= c.voltage_v <= pump.max_voltage_v
    valves = [m for _, m in series[f"{NS}/{topics.VALVE_COMMAND}"]]
    assert not any(v.fill_valve_open and v.drain_valve_open for v in valves)
    assert any(c.direction == 1 for c in cmds) and any(c.direction == -1 for c in cmds)


def test_clock_advanced_monotonically(recorded_run):
    _, _, run_dir = recorded_run
    _, series = _read_run(run_dir / "bag")
    clock = np.array([m.clock.sec + m.clock.nanosec * 1e-9 for _, m in series[topics.CLOCK]])
    assert len(clock) > 100
    assert np.all(np.diff(clock) >= 0.0)
    assert clock[-1] > 30.0, "the mission takes more than 30 s of simulated time"


def test_the_bag_holds_the_run_from_its_first_frame(recorded_run):
    """The plant's lockstep waits for the recorder's subscriptions (lockstep_wait_recorder):
    a recorder that discovers the plant a few wall seconds late used to miss the first ~30 s
    of simulated time of /clock and the plant's topics, and stamp what came before its first
    /clock at 0."""
    _, _, run_dir = recorded_run
    _, series = _read_run(run_dir / "bag")
    first_clock = series[topics.CLOCK][0][1].clock
    assert first_clock.sec + first_clock.nanosec * 1e-9 <= 0.2
    for topic in (topics.PLANT_STATE, topics.UNO_TELEMETRY, topics.DEPTH):
        stamp = series[f"{NS}/{topic}"][0][1].header.stamp
        assert stamp.sec + stamp.nanosec * 1e-9 <= 0.2, topic
        # logged at the receive time on the recorder's sim clock (as rosbag2 does), so never
        # before the frame's own time (a frame logged at 0 before the first /clock was)
        lag_s = np.array([t * 1e-9 - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
                          for t, m in series[f"{NS}/{topic}"]])
        assert lag_s.min() >= -0.5, (topic, lag_s.min())


@pytest.mark.long
def test_two_launchers_side_by_side_share_one_domain(start_process, tmp_path):
    """The vehicle computer runs controller + mission + recorder, the board computer runs the
    driver + plant; they meet over DDS in one domain (the shortest mission: a dive, a hold
    and a surfacing are what the split has to carry)."""
    env_domain = os.environ["ROS_DOMAIN_ID"]
    board = _launch(start_process, tmp_path, "board", "--nodes", "plant,driver",
                    "--domain-id", str(int(env_domain) + 1), "--no-summary",
                    mission="hil_short")
    vehicle = _launch(start_process, tmp_path, "vehicle", "--nodes",
                      "recorder,depth_controller,mission", "--domain-id",
                      str(int(env_domain) + 1), "--no-summary", mission="hil_short")
    assert vehicle.proc.wait(timeout=400) == 0, vehicle.output()[-3000:]
    result = json.loads((tmp_path / "vehicle" / "mission.json").read_text())
    assert [leg["success"] for leg in result["legs"]] == [True, True], result
    assert board.alive(), "the board launcher keeps running until stopped"
    assert board.stop() in (0, 130, -2), board.output()[-2000:]
