"""The serial backend against the real compiled firmware in simavr (vbs_uno.simavr):
banner wait, telemetry -> engineering units, commands -> pins, a corrupted line NAKed and
retried, and an unplug during which the firmware's own watchdog failsafe holds, then the
reconnect (no banner: the board kept running) that restores the commanded state."""
from __future__ import annotations

import time

import firmware_fixtures
import pytest
import serial
from vbs_drivers.backends.serial_backend import SerialBackend, SerialConfig
from vbs_drivers.calibration_procedures import KIND_PRESSURE_ZERO
from vbs_drivers.driver_core import DriverCore
from vbs_drivers.nodes.driver_params import CHECKS, PARAMETERS
from vbs_sim.calibration import Calibration
from vbs_sim.parameters import validate
from vbs_sim.plant import ActuatorCommand
from vbs_sim.profile import load_profile
from vbs_uno.board import pump_pwm_for_mv
from vbs_uno.codec import frame_line
from vbs_uno.simavr import SimavrBoard

pytestmark = pytest.mark.firmware
avr_build = firmware_fixtures.avr_build

FILL = ActuatorCommand(pump_voltage_v=12.0, pump_direction=1, fill_valve_open=True,
                       drain_valve_open=False)
RHO_G = 1025.0 * 9.81


class UnpluggablePort:
    """pyserial port whose cable the test can pull, and whose next pump line it can garble."""

    def __init__(self, real):
        self.real = real
        self.gone = False
        self.garble_next_pump = False
        self.out_of_range_next_pump = False

    def read(self, size=1):
        if self.gone:
            raise serial.SerialException("device disconnected (test)")
        return self.real.read(size)

    def write(self, data):
        if self.gone:
            raise serial.SerialException("device disconnected (test)")
        if self.garble_next_pump and b",P," in data:
            self.garble_next_pump = False
            data = data.replace(b",P,", b",P,9")          # digits added: the CRC fails
        elif self.out_of_range_next_pump and b",P," in data:
            self.out_of_range_next_pump = False            # a host bug: 5 V, CRC valid
            seq = int(data.split(b",")[2])
            data = frame_line("P", [seq, 1, 5000])
        return self.real.write(data)

    def close(self):
        self.real.close()


def wait_for(predicate, timeout_s=5.0, what=""):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def emu(avr_build, tmp_path):
    e = SimavrBoard(build_first=False, log_path=tmp_path / "harness.log")
    e.start()
    yield e
    e.stop()


def make_backend(emu, ports, frames, cable=None, **kw):
    values = dict(port=emu.pty_path, baud=115200, banner_timeout_s=3.0,
                  response_timeout_s=0.3, heartbeat_period_s=0.2, watchdog_ms=500,
                  telemetry_period_ms=50, reconnect_initial_s=0.05, reconnect_max_s=0.2,
                  link_timeout_s=0.5)
    values.update(kw)

    def open_port(path, baud):
        if cable is not None and not cable["plugged"]:
            raise serial.SerialException(f"could not open port {path}: no such device (test)")
        p = UnpluggablePort(serial.Serial(path, baud, timeout=0.02))
        ports.append(p)
        return p

    b = SerialBackend(SerialConfig(**values), clock_ns=time.monotonic_ns, open_port=open_port)
    b.start(frames.append)
    return b


def test_backend_streams_real_firmware_and_drives_its_pins(emu):
    ports, frames = [], []
    backend = make_backend(emu, ports, frames)
    try:
        wait_for(lambda: backend.health().state == "waiting_banner", what="port open")
        emu.set_adc0_voltage(1.5)                      # 39.8 m: inside the firmware's guard
        emu.run()                                      # boot: the banner comes now
        wait_for(lambda: len(frames) >= 3, what="telemetry")
        assert backend.health().firmware_version != ""
        # telemetry -> engineering units through the driver core (eq. 8-11)
        params = validate(PARAMETERS, {"backend": "serial"}, CHECKS)
        core = DriverCore(load_profile("standalone_vbs"), params, Calibration())
        out = core.on_telemetry(frames[-1])
        # 1.5 V -> 0.4 MPa gauge -> 39.8 m; the AVR truncates to a whole count (0.19 m)
        assert out.pressure.gauge_pa == pytest.approx(0.4e6, abs=2.0e3)
        assert out.pressure.depth_m == pytest.approx(0.4e6 / RHO_G, abs=0.2)
        assert backend.health().guard_crc == backend.health().guard_config.crc()
        # a pump line garbled on the wire: the firmware NAKs it with seq -1 (it cannot trust
        # the seq of a line whose CRC fails): counted as an unmatched reply, the command
        # times out and is retried
        ports[-1].garble_next_pump = True
        backend.send(FILL)
        pwm = pump_pwm_for_mv(12000)
        state = emu.wait_for_state(lambda s: s.fill_open and s.pwm_ocr == pwm, 3.0)
        assert not state.drain_open and state.pump_dir_high
        # the duty is measured from the pin's edges: the first report after the start can
        # cover a partial PWM window, so wait for a report of whole periods (3 s)
        tol_v = 14.8 / 256 + 0.01
        state = emu.wait_for_state(lambda s: 0.0 < s.pump_duty < 1.0
                                   and abs(s.pump_voltage_v() - 12.0) <= tol_v, 3.0)
        assert state.pump_voltage_v() == pytest.approx(12.0, abs=tol_v)
        h = backend.health()
        assert h.unmatched_replies == 1 and h.timeouts == 1 and h.naks == 0 and h.connected
        wait_for(lambda: frames[-1].pump_direction == 1 and frames[-1].fill_valve_open,
                 what="telemetry shows the pump on")
        # an out-of-range pump line with a valid CRC: NAKed with its seq and the reason
        ports[-1].out_of_range_next_pump = True
        backend.send(ActuatorCommand(13.0, 1, True, False))
        wait_for(lambda: backend.health().naks == 1, 3.0, what="NAK counted")
        assert "OUT_OF_RANGE" in backend.health().last_error
        emu.wait_for_state(lambda s: s.pwm_ocr == pump_pwm_for_mv(13000), 3.0)   # retried
    finally:
        backend.close()


def test_unplug_lets_the_firmware_failsafe_hold_then_reconnect_restores(emu):
    ports, frames = [], []
    cable = {"plugged": True}
    backend = make_backend(emu, ports, frames, cable=cable, banner_timeout_s=0.5)
    try:
        wait_for(lambda: backend.health().state == "waiting_banner", what="port open")
        emu.set_adc0_voltage(1.5)                       # under water (39.8 m)
        emu.run()
        wait_for(lambda: len(frames) >= 2, what="telemetry")
        backend.send(FILL)
        emu.wait_for_state(lambda s: s.fill_open and s.pump_duty > 0, 3.0)
        cable["plugged"] = False                        # cable pulled
        ports[-1].gone = True
        wait_for(lambda: not backend.health().connected, what="disconnect")
        # host silent > watchdog (0.5 s): the firmware stops the fill, opens the drain path
        # and drains with the pump (LINK_LOSS_DRAIN)
        state = emu.wait_for_state(lambda s: s.led and s.pump_duty > 0.9, 3.0)
        assert state.drain_open and not state.fill_open and not state.pump_dir_high
        assert backend.health().state == "disconnected"   # retrying with backoff
        cable["plugged"] = True                         # plugged back in
        # the board did not reset (no DTR in the emulator): no banner, a heartbeat proves it
        wait_for(lambda: backend.health().state == "streaming", 5.0, what="streaming again")
        state = emu.wait_for_state(lambda s: s.fill_open and s.pump_duty > 0 and not s.led,
                                   3.0)
        assert not state.drain_open
        h = backend.health()
        assert h.reconnects == 1 and "heartbeat" in h.firmware_version
        wait_for(lambda: not frames[-1].failsafe_active and frames[-1].pump_direction == 1,
                 what="telemetry: failsafe cleared, pump on")
    finally:
        backend.close()


def test_pressure_zero_calibration_through_the_firmware(emu):
    """Calibration over the serial path: V_offset from the firmware's oversampled ADC."""
    ports, frames = [], []
    params = validate(PARAMETERS, {"backend": "serial"}, CHECKS)
    core = DriverCore(load_profile("standalone_vbs"), params, Calibration())
    results = []

    def on_frame(f):
        out = core.on_telemetry(f)
        if out.command is not None:
            backend.send(out.command.command)
        if core.procedure is not None and core.procedure.done:
            results.append(core.procedure.result)
        frames.append(f)

    backend = make_backend(emu, ports, [])
    backend._on_frame = on_frame
    try:
        wait_for(lambda: backend.health().state == "waiting_banner", what="port open")
        emu.set_adc0_voltage(0.532)                    # this transducer's zero: 0.532 V
        emu.run()
        wait_for(lambda: len(frames) >= 2, what="telemetry")
        core.start_calibration(KIND_PRESSURE_ZERO, 0.0, 0.5)
        wait_for(lambda: results, 5.0, what="calibration result")
        assert results[0].success, results[0].message
        # one count (4.9 mV) of truncation by the AVR converter (noise-free input)
        assert results[0].values[0] == pytest.approx(0.532, abs=5.0 / 1023 + 1e-4)
    finally:
        backend.close()


@pytest.mark.ros
def test_driver_node_serial_backend_publishes_the_firmware_telemetry(emu, ros, start_python,
                                                                     tmp_path):
    """The node process with backend serial on the emulator's pty, over real DDS: same
    topics as the sim backend, plus the raw frames on uno/telemetry for recording."""
    from geometry_msgs.msg import PoseWithCovarianceStamped

    from vbs_interfaces.msg import BallastCommand, PumpCommand, UnoTelemetry

    emu.set_adc0_voltage(1.0)          # (1.0 - 0.5) V x 0.4 MPa/V = 0.2 MPa = 19.9 m
    emu.run()                          # booted before the driver opens the port: no banner
    node = start_python("-m", "vbs_drivers.nodes.driver_node", "--ros-args",
                        "-p", "backend:=serial", "-p", f"port:={emu.pty_path}",
                        "-p", "serial.banner_timeout_s:=0.5",
                        "-p", f"calibration_file:={tmp_path / 'cal.yaml'}",
                        "-p", "initial_water_mass_kg:=2.5",
                        "-p", "pump_proof.enabled:=false",   # the firmware alone: no water
                        name="serial_driver")
    assert node.wait_for_output("driver ready", 30), node.output()
    raw = ros.collect(UnoTelemetry, "uno/telemetry")
    depths = ros.collect(PoseWithCovarianceStamped, "depth")
    pumps = ros.collect(PumpCommand, "pump/command")
    assert ros.wait_for(lambda: len(raw) >= 3 and len(depths) >= 3, 20), node.output()
    assert raw[-1].pressure_adc_samples == 16
    assert -depths[-1].pose.pose.position.z == pytest.approx(0.2e6 / RHO_G, abs=0.2)
    ballast = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
    cmd = BallastCommand(mode=BallastCommand.MODE_RATE, rate_kg_s=0.07)

    def fill_reaches_pins():
        cmd.header.stamp = ros.node.get_clock().now().to_msg()
        ballast.publish(cmd)
        s = emu.pin_state()
        return s.fill_open and s.pwm_ocr > 0

    assert ros.wait_for(fill_reaches_pins, 15, period_s=0.1), node.output()
    # the driver writes the serial command before it publishes the topic: the pins can be
    # seen first, so wait for the message too
    assert ros.wait_for(lambda: any(m.direction == 1 and 9.0 <= m.voltage_v <= 14.0
                                    for m in list(pumps)), 5), node.output()
