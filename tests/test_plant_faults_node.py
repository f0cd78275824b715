"""Fault injection through the plant node (issue 10): the ``inject_fault`` service
(vbs_interfaces/srv/InjectFault) and a mission's ``faults:`` schedule as the plant's
``faults_file``; and the launcher checks that schedule before it starts anything."""
import os
import sys
import time

import pytest
from vbs_bringup.launcher import checked_parameters, node_specs, parse_args
from vbs_sim.nodes.fault_injection import KIND_NAMES

from vbs_sim import faults

pytestmark = pytest.mark.ros
PLANT = "vbs_sim.nodes.plant_node"


def test_every_fault_kind_has_its_number_in_the_service_definition():
    from vbs_interfaces.srv import InjectFault

    assert sorted(KIND_NAMES.values()) == sorted(faults.KINDS)
    assert KIND_NAMES[InjectFault.Request.KIND_CLEAR] == faults.CLEAR
    assert KIND_NAMES[InjectFault.Request.KIND_LINK_LOSS] == faults.LINK_LOSS


def _call(ros, client, **fields):
    from vbs_interfaces.srv import InjectFault

    assert client.wait_for_service(timeout_sec=20)
    future = client.call_async(InjectFault.Request(**fields))
    assert ros.wait_for(future.done, 10)
    return future.result()


def test_inject_fault_cuts_the_link_and_clear_restores_it(ros, start_python):
    from vbs_interfaces.msg import UnoTelemetry
    from vbs_interfaces.srv import InjectFault

    ns = f"/pf{os.getpid()}"
    telemetry = ros.collect(UnoTelemetry, f"{ns}/uno/telemetry")
    node = start_python("-m", PLANT, "--ros-args", "-r", f"__ns:={ns}",
                        "-p", "publish_clock:=true", "-p", "real_time_factor:=5.0",
                        name="plant")
    client = ros.node.create_client(InjectFault, f"{ns}/inject_fault")
    assert ros.wait_for(lambda: len(telemetry) > 5, 30), node.output()
    bad = _call(ros, client, kind=77)
    assert not bad.success and "kind 77: unknown" in bad.message
    bad = _call(ros, client, kind=InjectFault.Request.KIND_SENSOR_BIAS, value=500.0)
    assert not bad.success and "value = 500.0 [m] is out of range" in bad.message
    cut = _call(ros, client, kind=InjectFault.Request.KIND_LINK_LOSS)
    assert cut.success and cut.message == "inject link_loss", cut.message
    time.sleep(1.0)
    count = len(telemetry)
    time.sleep(2.0)                       # 10 s simulated at x5: no frame from the Uno
    assert len(telemetry) == count, "the link is cut: no telemetry"
    back = _call(ros, client, kind=InjectFault.Request.KIND_CLEAR)
    assert back.success
    assert ros.wait_for(lambda: len(telemetry) > count + 5, 10), "the link is back"
    assert node.wait_for_output("fault link_loss injected", 5)
    assert node.wait_for_output("fault link_loss cleared", 5), node.output()


def test_a_schedule_file_fires_in_the_plant(ros, start_python, tmp_path):
    from vbs_interfaces.msg import UnoTelemetry

    mission = tmp_path / "m.yaml"
    mission.write_text("legs:\n  - {depth_m: 5.0, hold_s: 1.0}\nfaults:\n"
                       "  - {kind: sensor_freeze, at_s: 15.0, duration_s: 3.0}\n")
    ns = f"/ps{os.getpid()}"
    telemetry = ros.collect(UnoTelemetry, f"{ns}/uno/telemetry")
    node = start_python("-m", PLANT, "--ros-args", "-r", f"__ns:={ns}",
                        "-p", "publish_clock:=true", "-p", "real_time_factor:=5.0",
                        "-p", f"faults_file:={mission}", name="plant")
    # (at 15 s simulated, 3 s wall at x5: the subscription has discovered the plant by then
    # even on a loaded machine; at 2 s it once had not, and saw no frame of the freeze)
    assert node.wait_for_output("fault scheduled: sensor_freeze for 3 s at t = 15 s", 30)
    assert node.wait_for_output("fault sensor_freeze for 3 s scheduled at t = 15 s", 30)
    assert node.wait_for_output("fault sensor_freeze ended", 30), node.output()
    frames = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.pressure_adc)
              for m in telemetry]
    frozen = {adc for t, adc in frames if 15.2 <= t <= 17.9}
    assert len(frozen) == 1, f"a frozen transducer gives one reading: {sorted(frozen)[:5]}"


def test_a_bad_fault_schedule_never_starts_the_plant(start_process, tmp_path):
    mission = tmp_path / "bad.yaml"
    mission.write_text("legs:\n  - {depth_m: 5.0, hold_s: 1.0}\nfaults:\n"
                       "  - {kind: leak, value: 3.0, at_s: 10}\n")
    runs = tmp_path / "runs"
    p = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--nodes", "plant",
                       "--mission", str(mission), "--runs-dir", str(runs), "--no-summary"],
                      name="bad-faults")
    assert p.proc.wait(timeout=60) == 2, p.output()
    lines = [line for line in p.output().splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in p.output()
    assert all(w in lines[0] for w in (str(mission), "fault 1", "leak", "value = 3.0",
                                       "[kg/s]", "[0.0, 1.0]")), lines[0]
    assert not runs.exists()


def test_the_launcher_gives_a_plant_the_mission_as_its_fault_schedule(tmp_path):
    mission = tmp_path / "m.yaml"
    mission.write_text("legs:\n  - {depth_m: 5.0, hold_s: 1.0}\nfaults:\n"
                       "  - {kind: link_loss, at_depth_m: 3.0}\n")
    args = parse_args(["--nodes", "plant", "--mission", str(mission)])
    params = checked_parameters(args, node_specs(args, ["plant"]), tmp_path)
    assert params["/**/plant"]["ros__parameters"]["faults_file"] == str(mission.resolve())
    plain = parse_args(["--nodes", "plant"])     # default_dive: no faults, no file
    params = checked_parameters(plain, node_specs(plain, ["plant"]), tmp_path)
    assert "faults_file" not in params.get("/**/plant", {}).get("ros__parameters", {})
