"""Serial backend against a pty pair with a fake Uno speaking the vbs_uno protocol on the other
end: banner wait, the guard configuration (G) and its CRC against the profile's, telemetry
parsing (autonomy, guard, pulse, net pulses), one command in flight, safe command order,
pulses as O/U frames sent once, malformed-line and NAK counting, reconnect with exponential
backoff after the port disappears."""
from __future__ import annotations

import os
import select
import threading
import time
import tty
from dataclasses import replace
from pathlib import Path

import pytest
from vbs_drivers.backends.base import Pulse
from vbs_drivers.backends.serial_backend import SerialBackend, SerialConfig
from vbs_sim.plant import ActuatorCommand
from vbs_uno.frames import (
    Ack,
    Banner,
    Command,
    DropWeightRelease,
    GuardRequest,
    Heartbeat,
    Nak,
    ProtocolError,
    PumpPulse,
    SetPump,
    SetTelemetryPeriod,
    SetValves,
    SetWatchdog,
    Telemetry,
    ValvePulse,
)
from vbs_uno.guard import GuardConfig

from vbs_uno import board, codec, protocol

FILL = ActuatorCommand(pump_voltage_v=12.0, pump_direction=1, fill_valve_open=True,
                       drain_valve_open=False)
OFF = ActuatorCommand()
GUARD = GuardConfig(416, 421, 413, 103, 2000, 3000, 437, 20000)
OTHER_GUARD = GuardConfig(300, 310, 290, 103, 2000, 3000, 330, 20000)


class FakeUno:
    """The board end of a pty: answers every command, streams telemetry when booted."""

    def __init__(self, link: Path, guard: GuardConfig = GUARD):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.link = link
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(os.ttyname(self.slave))
        self.commands: list[Command] = []
        self.lines_before_banner = 0
        self.nak_types: set[type] = set()
        self.in_flight_violations = 0
        self.booted = False
        self.guard = guard
        self.autonomy = 0
        self.seq = 0
        self.pulses = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def write(self, data: bytes) -> None:
        with self._lock:
            os.write(self.master, data)

    def boot(self) -> None:
        self.write(b"\x00\xffgarbage from the bootloader\n")
        self.write(codec.encode(Banner(protocol.FIRMWARE_VERSION, protocol.PROTOCOL_VERSION, 1,
                                       14800, 16, self.guard.crc())))
        self.booted = True

    def telemetry(self) -> None:
        self.seq += 1
        self.pulses += 3
        self.write(codec.encode(Telemetry(self.seq, self.seq * 20, 16 * 300, 16, self.pulses,
                                          -self.pulses, 0, 0, False, False, self.autonomy, 1,
                                          0, 0)))

    def _answer(self, cmd: Command) -> None:
        if type(cmd) in self.nak_types:
            self.write(codec.encode(Nak(cmd.seq, protocol.Reason.OUT_OF_RANGE)))
            return
        values: tuple[int, ...] = ()
        if isinstance(cmd, SetPump | PumpPulse):
            values = (board.pump_pwm_for_mv(cmd.voltage_mv),)
        elif isinstance(cmd, Heartbeat):
            values = (2000, 100)
        elif isinstance(cmd, GuardRequest):
            values = (*self.guard.wire_values(), self.guard.crc())
        elif isinstance(cmd, DropWeightRelease):
            values = (int(protocol.DropWeight.HOST),)
        type_char = {SetPump: "P", SetValves: "V", SetTelemetryPeriod: "R",
                     SetWatchdog: "W", Heartbeat: "H", ValvePulse: "O", PumpPulse: "U",
                     GuardRequest: "G", DropWeightRelease: "D"}[type(cmd)]
        time.sleep(0.005)   # the board takes a moment: a second command now would be a bug
        ready, _, _ = select.select([self.master], [], [], 0)
        if ready:
            self.in_flight_violations += 1
        self.write(codec.encode(Ack(cmd.seq, type_char, values)))

    def _run(self) -> None:
        assembler = codec.LineAssembler(protocol.COMMAND_LINE_MAX)
        last_t = time.monotonic()
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.master], [], [], 0.01)
                if ready:
                    data = os.read(self.master, 256)
                    for line in assembler.feed(data):
                        if line is None:
                            continue
                        if not self.booted:
                            self.lines_before_banner += 1
                            continue
                        cmd = codec.parse_command(line)
                        if isinstance(cmd, ProtocolError):
                            continue
                        self.commands.append(cmd)
                        self._answer(cmd)
                if self.booted and time.monotonic() - last_t >= 0.02:
                    last_t = time.monotonic()
                    self.telemetry()
            except OSError:
                return

    def unplug(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        os.close(self.master)
        os.close(self.slave)
        self.link.unlink()


def config(link: Path, **kw) -> SerialConfig:
    values = dict(port=str(link), baud=115200, banner_timeout_s=3.0, response_timeout_s=0.3,
                  heartbeat_period_s=0.2, watchdog_ms=2000, telemetry_period_ms=20,
                  reconnect_initial_s=0.05, reconnect_max_s=0.4, link_timeout_s=0.5)
    values.update(kw)
    return SerialConfig(**values)


def wait_for(predicate, timeout_s: float = 5.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what or predicate}")


@pytest.fixture
def rig(tmp_path):
    link = tmp_path / "ttyUNO"
    uno = FakeUno(link)
    frames = []
    opens: list[float] = []

    def open_port(path, baud):
        opens.append(time.monotonic())
        import serial
        return serial.Serial(path, baud, timeout=0.02)

    backend = SerialBackend(config(link, expected_guard=GUARD), clock_ns=time.monotonic_ns,
                            open_port=open_port)
    backend.start(frames.append)
    state = {"uno": uno}
    yield backend, state, frames, opens, link
    backend.close()
    try:
        state["uno"].unplug()
    except OSError:
        pass


def test_waits_for_banner_then_configures_and_streams_telemetry(rig):
    backend, state, frames, _, _ = rig
    uno = state["uno"]
    wait_for(lambda: backend.health().state == "waiting_banner", what="waiting_banner")
    time.sleep(0.2)
    assert uno.lines_before_banner == 0          # nothing sent before the banner
    uno.boot()
    wait_for(lambda: len(frames) >= 5, what="telemetry frames")
    kinds = [type(c) for c in uno.commands[:3]]
    assert kinds == [GuardRequest, SetWatchdog, SetTelemetryPeriod]
    f = frames[-1]
    assert f.pressure_adc == pytest.approx(300.0) and f.pressure_adc_samples == 16
    assert f.flow_pulses == 3 * f.seq and f.net_flow_pulses == -3 * f.seq
    assert (f.autonomy_state, f.guard_level, f.pulse_state) == (0, 1, 0)
    h = backend.health()
    assert h.connected and h.state == "streaming"
    assert h.firmware_version == protocol.FIRMWARE_VERSION
    assert h.malformed_lines >= 1                # the bootloader garbage line
    assert (h.guard_config, h.guard_crc, h.guard_crc_match) == (GUARD, GUARD.crc(), True)


def test_a_firmware_built_for_another_vehicle_is_reported(tmp_path):
    link = tmp_path / "ttyUNO"
    uno = FakeUno(link, guard=OTHER_GUARD)
    backend = SerialBackend(config(link, expected_guard=GUARD), clock_ns=time.monotonic_ns)
    backend.start(lambda frame: None)
    try:
        wait_for(lambda: backend.health().state == "waiting_banner")
        uno.boot()
        wait_for(lambda: backend.health().guard_crc_match is not None, what="guard read")
        h = backend.health()
        assert h.guard_crc_match is False and h.guard_config == OTHER_GUARD
        assert "guard CRC mismatch" in h.last_error and "300,310,290" in h.last_error
    finally:
        backend.close()
        uno.unplug()


def test_pulses_go_out_once_as_o_and_u_after_their_idle_command(rig):
    backend, state, frames, _, _ = rig
    uno = state["uno"]
    wait_for(lambda: backend.health().state == "waiting_banner")
    uno.boot()
    wait_for(lambda: len(frames) >= 2)
    backend.send(OFF, Pulse(+1, 0.0, 12))
    wait_for(lambda: any(isinstance(c, ValvePulse) for c in uno.commands), what="O frame")
    backend.send(OFF, Pulse(-1, 12.5, 340))
    wait_for(lambda: any(isinstance(c, PumpPulse) for c in uno.commands), what="U frame")
    time.sleep(0.5)                                         # heartbeats only from here on
    pulses = [c for c in uno.commands if isinstance(c, ValvePulse | PumpPulse)]
    assert [(type(c), c.direction, getattr(c, "voltage_mv", 0), c.ms) for c in pulses] == [
        (ValvePulse, 1, 0, 12), (PumpPulse, -1, 12500, 340)]
    first_pulse = uno.commands.index(pulses[0])
    assert any(isinstance(c, SetValves) and not c.fill_open and not c.drain_open
               for c in uno.commands[:first_pulse])        # the idle command went first
    assert backend.health().pulses_sent == 2
    # a refused pulse is reported and never resent; an invalid one is not sent
    uno.nak_types.add(ValvePulse)
    backend.send(OFF, Pulse(+1, 0.0, 20))
    wait_for(lambda: backend.health().naks >= 1, what="NAK of the pulse")
    backend.send(OFF, Pulse(+1, 0.0, protocol.PULSE_MS_MAX + 1))
    wait_for(lambda: "ms=" in backend.health().last_error, what="pulse out of range")
    time.sleep(0.5)
    assert len([c for c in uno.commands if isinstance(c, ValvePulse)]) == 2
    assert backend.health().pulses_sent == 2


def _booted_and_filling(rig):
    """The Uno booted and streaming, a fill sent and its pump command seen: (backend, uno)."""
    backend, state, frames, _, _ = rig
    uno = state["uno"]
    wait_for(lambda: backend.health().state == "waiting_banner")
    uno.boot()
    wait_for(lambda: len(frames) >= 2)
    backend.send(FILL)
    wait_for(lambda: any(isinstance(c, SetPump) and c.direction == 1 for c in uno.commands))
    return backend, uno


def test_commands_one_in_flight_valves_before_pump_and_pump_off_first(rig):
    backend, uno = _booted_and_filling(rig)
    actuation = [c for c in uno.commands if isinstance(c, SetPump | SetValves)]
    # firmware state unknown after connecting: pump off first, then the valve, then the pump
    first_valves = next(i for i, c in enumerate(actuation) if isinstance(c, SetValves))
    assert actuation[first_valves].fill_open and not actuation[first_valves].drain_open
    assert all(c.direction == 0 for c in actuation[:first_valves])
    assert actuation[-1] == SetPump(actuation[-1].seq, 1, 12000)
    n = len(uno.commands)
    backend.send(OFF)
    wait_for(lambda: any(isinstance(c, SetValves) and not c.fill_open
                         for c in uno.commands[n:]))
    tail = [c for c in uno.commands[n:] if isinstance(c, SetPump | SetValves)]
    assert isinstance(tail[0], SetPump) and tail[0].direction == 0   # pump off first
    assert uno.in_flight_violations == 0
    assert all(len(codec.encode(c)) <= board.UNO_RX_BUFFER_BYTES for c in uno.commands)


def test_a_release_goes_out_once_as_d_before_the_actuators(rig):
    backend, uno = _booted_and_filling(rig)
    n = len(uno.commands)
    backend.send(replace(OFF, release_drop_weight=True))
    wait_for(lambda: any(isinstance(c, SetValves) for c in uno.commands[n:]), what="V")
    backend.send(replace(OFF, drain_valve_open=True, release_drop_weight=True))
    wait_for(lambda: any(isinstance(c, SetValves) and c.drain_open for c in uno.commands[n:]))
    tail = uno.commands[n:]
    assert isinstance(tail[0], DropWeightRelease)           # first, before the pump stops
    assert sum(isinstance(c, DropWeightRelease) for c in tail) == 1


def test_malformed_lines_and_naks_are_counted(rig):
    backend, state, frames, _, _ = rig
    uno = state["uno"]
    wait_for(lambda: backend.health().state == "waiting_banner")
    uno.boot()
    wait_for(lambda: len(frames) >= 2)
    before = backend.health().malformed_lines
    good = codec.encode(Telemetry(999, 1, 16, 16, 0, 0, 0, 0, False, False, 0, 0, 0, 0))
    uno.write(good[:-4] + b"00\n")             # bad CRC
    uno.write(b"$VBS2,T,1,2*\n")                # bad framing
    wait_for(lambda: backend.health().malformed_lines >= before + 2, what="malformed count")
    uno.nak_types.add(SetPump)
    backend.send(FILL)
    wait_for(lambda: backend.health().naks >= 1, what="NAK count")
    assert "OUT_OF_RANGE" in backend.health().last_error
    assert all(f.seq != 999 for f in frames)    # the corrupted frame was not delivered


def test_reconnects_with_backoff_after_the_port_disappears(rig):
    backend, state, frames, opens, link = rig
    wait_for(lambda: backend.health().state == "waiting_banner")
    state["uno"].boot()
    wait_for(lambda: len(frames) >= 2)
    backend.send(FILL)
    wait_for(lambda: any(isinstance(c, SetPump) and c.direction == 1
                         for c in state["uno"].commands))
    state["uno"].unplug()                                    # USB cable pulled
    wait_for(lambda: not backend.health().connected, what="disconnect")
    t_unplug = time.monotonic()
    time.sleep(1.2)
    attempts = [t for t in opens if t > t_unplug]
    gaps = [b - a for a, b in zip(attempts, attempts[1:], strict=False)]
    assert len(attempts) >= 3
    assert all(g2 >= g1 * 0.8 for g1, g2 in zip(gaps, gaps[1:], strict=False))   # non-decreasing (backoff)
    assert max(gaps) <= 0.4 + 0.15                                  # capped at reconnect_max_s
    uno2 = FakeUno(link)                                     # plugged back in
    state["uno"] = uno2
    wait_for(lambda: backend.health().state == "waiting_banner", what="reopen")
    uno2.boot()
    n = len(frames)
    wait_for(lambda: len(frames) > n + 2, what="frames after reconnect")
    wait_for(lambda: any(isinstance(c, SetPump) and c.direction == 1 for c in uno2.commands),
             what="wanted state re-sent")
    h = backend.health()
    assert h.reconnects == 1 and h.connected
