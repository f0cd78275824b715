"""The driver node as a separate process over real DDS (sim backend): telemetry and ballast
commands in; pump/valve commands, pressure, depth, tank, diagnostics out; lockstep stamps;
the stale-command failsafe; the calibrate service; a bad parameter fails at start-up."""
from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseWithCovarianceStamped  # noqa: E402
from sensor_msgs.msg import FluidPressure  # noqa: E402

from vbs_interfaces.msg import (  # noqa: E402
    ActuatorState,
    BallastCommand,
    PumpCommand,
    TankState,
    UnoTelemetry,
    ValveCommand,
)
from vbs_interfaces.srv import Calibrate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RHO_G = 1025.0 * 9.81
# the driver's default conversion (bin centre, issue 11): V = (counts + 0.5) 5/1024, so the
# mean reading of 20 m is the inverse of that and eq. 10-11
ADC_20M = (0.5 + RHO_G * 20.0 / 0.4e6) * 1024 / 5.0 - 0.5


def stamp(t_s: float) -> Time:
    sec = int(t_s)
    return Time(sec=sec, nanosec=int(round((t_s - sec) * 1e9)))


def stamp_s(s: Time) -> float:
    return s.sec + s.nanosec * 1e-9


class TelemetrySource:
    """Publishes Uno-style telemetry at 20 Hz on a synthetic clock (sim time) in a thread."""

    def __init__(self, ros, adc: float = ADC_20M):
        self.pub = ros.node.create_publisher(UnoTelemetry, "uno/telemetry", 10)
        self.t = 0.0
        self.seq = 0
        self.adc = adc
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            m = UnoTelemetry()
            self.t += 0.05
            self.seq += 1
            m.header.stamp = stamp(self.t)
            m.seq = self.seq
            m.pressure_adc = self.adc
            m.pressure_adc_samples = 16
            self.pub.publish(m)
            time.sleep(0.05)

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=2)


@pytest.fixture
def driver(start_python, tmp_path):
    p = start_python("-m", "vbs_drivers.nodes.driver_node", "--ros-args", "-p", "backend:=sim",
                     "-p", f"calibration_file:={tmp_path / 'cal.yaml'}",
                     "-p", "command_timeout_s:=0.5", "-p", "failsafe_action:=drain",
                     "-p", "initial_water_mass_kg:=2.5", "-p", "diagnostics_period_s:=0.2",
                     "-p", "pump_proof.enabled:=false",   # synthetic telemetry: no water
                     name="driver")
    assert p.wait_for_output("driver ready", 30), p.output()
    return p


def test_driver_node_converts_telemetry_and_answers_ballast_commands(ros, driver, tmp_path):
    pumps = ros.collect(PumpCommand, "pump/command")
    valves = ros.collect(ValveCommand, "valves/command")
    pressures = ros.collect(FluidPressure, "pressure")
    depths = ros.collect(PoseWithCovarianceStamped, "depth")
    tanks = ros.collect(TankState, "tank")
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    actuators = ros.collect(ActuatorState, "actuators/state")
    ballast = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
    assert ros.wait_for(lambda: ros.node.count_subscribers("uno/telemetry") > 0 and
                        ballast.get_subscription_count() > 0, 20), driver.output()
    source = TelemetrySource(ros)
    try:
        assert ros.wait_for(lambda: len(depths) >= 5 and len(tanks) >= 5, 20), driver.output()
        # -- engineering units, stamped with the telemetry stamp
        p = pressures[-1]
        assert p.fluid_pressure == pytest.approx(101325.0 + RHO_G * 20.0, rel=1e-6)
        assert 0.0 < p.variance < (0.4e6 * 5 / 1023) ** 2           # below one count squared
        d = depths[-1]
        assert d.pose.pose.position.z == pytest.approx(-20.0, abs=1e-6)   # ENU: z = -depth
        assert d.header.frame_id == "odom"
        assert d.pose.covariance[14] == pytest.approx(p.variance / RHO_G ** 2, rel=1e-6)
        assert d.pose.covariance[0] == pytest.approx(1.0e6)
        assert tanks[-1].water_mass_kg == pytest.approx(2.5)
        assert stamp_s(p.header.stamp) == pytest.approx(round(stamp_s(p.header.stamp) / 0.05)
                                                        * 0.05, abs=1e-6)
        # -- before any ballast command: a hold command answers every frame
        assert ros.wait_for(lambda: len(pumps) >= 3, 10)
        assert all(m.direction == 0 and m.voltage_v == 0.0 for m in pumps)
        # -- a fill command is answered with its own stamp
        t_cmd = source.t
        pumps.clear()
        valves.clear()
        cmd = BallastCommand(mode=BallastCommand.MODE_RATE, rate_kg_s=0.07)

        def send_fresh():
            cmd.header.stamp = stamp(source.t)
            ballast.publish(cmd)
            return any(m.direction == 1 for m in pumps)

        assert ros.wait_for(send_fresh, 10, period_s=0.05), driver.output()
        on = next(m for m in pumps if m.direction == 1)
        assert 9.0 <= on.voltage_v <= 14.0
        assert stamp_s(on.header.stamp) >= t_cmd - 1e-9
        assert any(v.fill_valve_open and not v.drain_valve_open for v in valves)
        # the applied state with the pump model's electrical estimate; energy accumulates
        assert ros.wait_for(lambda: sum(a.pump_direction == 1 for a in actuators) >= 3, 5)
        running = [a for a in actuators if a.pump_direction == 1]
        assert running[-1].pump_power_w > 0.0
        assert running[-1].pump_energy_j > running[0].pump_energy_j
        # -- diagnostics report the link, commands, interlocks, calibration
        assert ros.wait_for(lambda: diags, 5)
        names = {s.name for s in diags[-1].status}
        assert {"vbs_driver: link", "vbs_driver: commands", "vbs_driver: interlocks",
                "vbs_driver: calibration"} <= names
        # -- rejected command counted
        bad = BallastCommand(mode=BallastCommand.MODE_RATE, rate_kg_s=float("nan"))
        bad.header.stamp = stamp(source.t)
        ballast.publish(bad)

        def rejected_reported():
            for arr in diags[-3:]:
                for s in arr.status:
                    if s.name == "vbs_driver: commands":
                        kv = {v.key: v.value for v in s.values}
                        if kv.get("rejected") == "1":
                            return True
            return False

        assert ros.wait_for(rejected_reported, 5), driver.output()
        # -- stop commanding: after 0.5 s of telemetry time the failsafe drains, answering
        #    every frame with the telemetry stamp
        pumps.clear()
        assert ros.wait_for(lambda: sum(m.direction == -1 for m in pumps) >= 3, 10), \
            driver.output()
        drains = [m for m in pumps if m.direction == -1]
        assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in drains}) == len(drains)
        assert all(9.0 <= m.voltage_v <= 14.0 for m in drains)

        def failsafe_reported():
            return any(s.name == "vbs_driver: commands" and "failsafe" in s.message
                       for s in diags[-1].status)

        assert ros.wait_for(failsafe_reported, 5)
        # -- calibrate: pressure zero over 0.3 s of telemetry (here the port reads 20 m, so
        #    V_offset is the 20 m voltage: the service stores what it measured)
        client = ros.node.create_client(Calibrate, "calibrate")
        assert client.wait_for_service(10)
        reply = client.call(Calibrate.Request(kind=Calibrate.Request.KIND_PRESSURE_ZERO,
                                              duration_s=0.3), 15)
        assert reply is not None and reply.success, reply
        assert reply.values[0] == pytest.approx((ADC_20M + 0.5) * 5 / 1024, abs=1e-6)
        assert Path(reply.calibration_file).exists()
        assert ros.wait_for(lambda: any(
            d.pose.pose.position.z == pytest.approx(0.0, abs=1e-6) for d in depths[-3:]), 5)
    finally:
        source.stop()


def test_invalid_parameter_fails_at_startup_naming_it(start_python):
    p = start_python("-m", "vbs_drivers.nodes.driver_node", "--ros-args",
                     "-p", "backend:=usb", name="bad_driver")
    assert p.proc.wait(timeout=30) == 2
    out = p.output()
    assert "backend" in out and "usb" in out and "Traceback" not in out
    p2 = start_python("-m", "vbs_drivers.nodes.driver_node", "--ros-args",
                      "-p", "limits.valve_settle_s:=99.0", name="bad_driver2")
    assert p2.proc.wait(timeout=30) == 2
    assert "limits.valve_settle_s" in p2.output()


def test_driver_exits_cleanly_on_sigterm(start_python, tmp_path):
    p = start_python("-m", "vbs_drivers.nodes.driver_node", "--ros-args",
                     "-p", f"calibration_file:={tmp_path / 'c.yaml'}", name="term_driver")
    assert p.wait_for_output("driver ready", 30), p.output()
    import signal
    p.proc.send_signal(signal.SIGTERM)
    assert p.proc.wait(timeout=10) == 0
    assert "Traceback" not in p.output()
