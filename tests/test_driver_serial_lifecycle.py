"""The managed driver against the compiled firmware in simavr (serial backend, protocol 2):
configure checks the firmware version and reports the guard configuration and its CRC match
on /diagnostics; activate arms; a firmware built for another vehicle (guard CRC differs from
the driver's profile) is an ERROR and activate is refused with the reason; a MODE_MASS_STEP
goes out as one pulse command."""
from __future__ import annotations

from pathlib import Path

import firmware_fixtures
import pytest
from vbs_uno.protocol import FIRMWARE_VERSION
from vbs_uno.simavr import SimavrBoard

pytestmark = [pytest.mark.firmware, pytest.mark.ros]
avr_build = firmware_fixtures.avr_build

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402

from vbs_interfaces.msg import ActuatorState, BallastCommand  # noqa: E402

PROFILES = Path(__file__).resolve().parents[1] / "src/vbs_sim/vbs_sim/profiles"


@pytest.fixture
def emu(avr_build, tmp_path):
    """Not booted yet: the test boots it once the driver has opened the port, as a real Uno
    resets when its port opens."""
    e = SimavrBoard(build_first=False, log_path=tmp_path / "harness.log")
    e.start()
    e.set_adc0_voltage(0.8)            # (0.8 - 0.5) V x 0.4 MPa/V: 11.9 m
    yield e
    e.stop()


def other_vehicle(tmp_path: Path) -> Path:
    """The default profile with other guard levels: the firmware was not built for it."""
    text = (PROFILES / "standalone_vbs.yaml").read_text()
    for key, old, new in (("guard_fill_floor_depth_m", "60.5", "50.5"),
                          ("guard_warning_depth_m", "61.0", "51.0"),
                          ("guard_critical_depth_m", "62.0", "52.0")):
        line = next(x for x in text.splitlines() if x.strip().startswith(key + ":"))
        text = text.replace(line, line.replace(old, new, 1))
    path = tmp_path / "other_vehicle.yaml"
    path.write_text(text.replace("name: standalone_vbs", "name: other_vehicle"))
    return path


def start(start_python, emu, tmp_path, *extra):
    args = ["-m", "vbs_drivers.nodes.driver_node", "--ros-args", "-p", "backend:=serial",
            "-p", f"port:={emu.pty_path}", "-p", "serial.banner_timeout_s:=10.0",
            "-p", f"calibration_file:={tmp_path / 'cal.yaml'}", "-p", "autostart:=false",
            "-p", "diagnostics_period_s:=0.2", "-p", "initial_water_mass_kg:=2.5",
            "-p", "pump_proof.enabled:=false"]      # the firmware alone: no water moves
    for e in extra:
        args += ["-p", e]
    p = start_python(*args, name="serial_driver")
    assert p.wait_for_output("driver ready", 30), p.output()
    return p


def link_status(diags):
    for arr in reversed(diags):
        for s in arr.status:
            if s.name == "vbs_driver: link":
                return s, {v.key: v.value for v in s.values}
    return None, {}


def transition(ros, tid: int, boot: SimavrBoard | None = None) -> bool:
    """Change the driver's state; ``boot``: boot that board once the transition runs."""
    client = ros.node.create_client(ChangeState, "/driver/change_state")
    assert client.wait_for_service(20)
    future = client.call_async(ChangeState.Request(transition=Transition(id=tid)))
    if boot is not None:
        ros.wait_for(lambda: False, 1.0)      # the driver has opened the port and waits
        boot.run()
    assert ros.wait_for(future.done, 40)
    reply = future.result()
    return bool(reply and reply.success)


def state(ros) -> int:
    client = ros.node.create_client(GetState, "/driver/get_state")
    assert client.wait_for_service(20)
    return client.call(GetState.Request(), 10).current_state.id


def test_configure_checks_the_firmware_and_activate_arms(emu, ros, start_python, tmp_path):
    driver = start(start_python, emu, tmp_path)
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    states = ros.collect(ActuatorState, "actuators/state")
    assert transition(ros, Transition.TRANSITION_CONFIGURE, boot=emu), driver.output()
    assert ros.wait_for(lambda: link_status(diags)[1].get("guard_crc_match") == "True", 15), \
        link_status(diags)
    status, values = link_status(diags)
    assert values["firmware_version"] == FIRMWARE_VERSION
    assert float(values["guard_critical_depth_m"]) == pytest.approx(62.0, abs=0.2)
    assert float(values["guard_warning_depth_m"]) == pytest.approx(61.0, abs=0.2)
    # fed with holds while inactive: the firmware's watchdog never takes over
    ros.wait_for(lambda: False, 3.0)                  # > the 2 s watchdog
    assert ros.wait_for(lambda: link_status(diags)[1].get("uno_autonomy") == "HOST", 10)
    assert transition(ros, Transition.TRANSITION_ACTIVATE), driver.output()
    assert state(ros) == State.PRIMARY_STATE_ACTIVE
    # a mass step goes out as one pulse command (O at 11.9 m: a fill valve pulse)
    ballast = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
    assert ros.wait_for(lambda: ballast.get_subscription_count() > 0, 10)

    def stepped():
        m = BallastCommand(mode=BallastCommand.MODE_MASS_STEP, mass_step_kg=0.004,
                           step_id=9, source="/test_harness")
        m.header.stamp = ros.node.get_clock().now().to_msg()
        ballast.publish(m)
        return any(s.last_step_id == 9 for s in states) and \
            link_status(diags)[1].get("pulses_sent") == "1"

    assert ros.wait_for(stepped, 15, period_s=0.1), driver.output()


def test_a_firmware_built_for_another_vehicle_is_refused_at_activate(emu, ros, start_python,
                                                                     tmp_path):
    driver = start(start_python, emu, tmp_path, f"profile:={other_vehicle(tmp_path)}")
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    assert transition(ros, Transition.TRANSITION_CONFIGURE, boot=emu), driver.output()
    assert ros.wait_for(lambda: link_status(diags)[1].get("guard_crc_match") == "False", 15)
    status, _ = link_status(diags)
    assert status.level == bytes([2]) and "CRC" in status.message
    assert not transition(ros, Transition.TRANSITION_ACTIVATE)
    assert state(ros) == State.PRIMARY_STATE_INACTIVE
    assert driver.wait_for_output("activate refused", 5)
