"""Serial backend: the Arduino Uno firmware over a serial port (real /dev/ttyACM* or a pty).

One I/O thread owns the port and a ``vbs_drivers.link.UnoLink``:
- opens the port (pyserial), waits for the firmware's ready banner (a real Uno resets when
  the port opens and says nothing during its bootloader delay); if no banner comes, a
  heartbeat ACK proves a firmware that was already running;
- reads the firmware's depth guard (G) and compares its CRC (banner and G) with the one of
  the configuration the driver computed from its profile (`SerialConfig.expected_guard`):
  `LinkHealth.guard_crc_match` (False: the firmware was built for another vehicle);
- sets the firmware watchdog and telemetry period, then streams: telemetry frames are parsed
  by vbs_uno.codec and handed to the driver, stamped with the driver's clock at reception
  (with the firmware's autonomy, guard and pulse states and its signed net pulse count);
- actuator commands are request/response, exactly one line (<= 41 bytes) in flight, so the
  Uno's 64-byte receive buffer cannot overflow; only the newest wanted command is applied,
  in a safe order (pump off before the valves change, valves before the pump starts);
- a pulse (`send(command, pulse)`) goes out once as O (valve) or U (pump) after the command
  that came with it (an idle P/V does not cancel a running pulse); a refused or unanswered
  pulse is reported, never resent (it could run twice);
- heartbeats keep the firmware watchdog fed when nothing changes;
- on any port error (unplug) it closes the port and retries with exponential backoff
  (reconnect_initial_s doubling up to reconnect_max_s); meanwhile the firmware's own
  watchdog failsafe holds the hardware safe. A banner in mid-session (the board reset) makes
  it re-send the configuration and the wanted state.
Malformed lines, NAKs and timeouts are counted for /diagnostics.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from vbs_sim.plant import ActuatorCommand
from vbs_uno.frames import (
    Banner,
    Command,
    DropWeightRelease,
    Heartbeat,
    ProtocolError,
    PumpPulse,
    SetPump,
    SetValves,
    Telemetry,
    ValvePulse,
)
from vbs_uno.guard import GuardConfig

from vbs_drivers.backends.base import Backend, FrameCallback, LinkHealth, Pulse
from vbs_drivers.link import CommandRejected, CommandTimeout, UnoLink
from vbs_drivers.telemetry import RawTelemetry

MV_PER_V = 1000.0
READ_TIMEOUT_S = 0.02      # pyserial read timeout: the I/O loop's pace when idle
MAX_TIMEOUTS_IN_ROW = 3    # unanswered commands in a row before the port is reopened


@dataclass(frozen=True)
class SerialConfig:
    port: str
    baud: int
    banner_timeout_s: float
    response_timeout_s: float
    heartbeat_period_s: float
    watchdog_ms: int
    telemetry_period_ms: int
    reconnect_initial_s: float
    reconnect_max_s: float
    link_timeout_s: float
    expected_guard: GuardConfig | None = None   # the profile's (vbs_sim.uno_guard)

    @classmethod
    def from_params(cls, params: dict, expected_guard: GuardConfig | None = None
                    ) -> SerialConfig:
        return cls(port=params["port"], baud=params["baud"],
                   banner_timeout_s=params["serial.banner_timeout_s"],
                   response_timeout_s=params["serial.response_timeout_s"],
                   heartbeat_period_s=params["serial.heartbeat_period_s"],
                   watchdog_ms=params["serial.watchdog_ms"],
                   telemetry_period_ms=params["serial.telemetry_period_ms"],
                   reconnect_initial_s=params["serial.reconnect_initial_s"],
                   reconnect_max_s=params["serial.reconnect_max_s"],
                   link_timeout_s=params["link_timeout_s"], expected_guard=expected_guard)


def _open_pyserial(path: str, baud: int):
    import serial  # optional dependency: pyserial, only where a port is opened

    return serial.Serial(path, baud, timeout=READ_TIMEOUT_S)


def raw_from_protocol(t: Telemetry, stamp_ns: int) -> RawTelemetry:
    return RawTelemetry(stamp_s=stamp_ns * 1e-9, seq=t.seq, uno_time_ms=t.uno_time_ms,
                        pressure_adc=t.pressure_adc, pressure_adc_samples=t.pressure_adc_samples,
                        flow_pulses=t.flow_pulses, pump_pwm=t.pump_pwm,
                        pump_direction=t.pump_direction, fill_valve_open=t.fill_valve_open,
                        drain_valve_open=t.drain_valve_open, failsafe_active=t.failsafe_active,
                        rejected_commands=t.rejected_commands, stamp_ns=stamp_ns,
                        autonomy_state=t.autonomy, guard_level=t.guard, pulse_state=t.pulse,
                        net_flow_pulses=t.net_flow_pulses, drop_weight_state=t.drop_weight)


def pulse_frame(seq: int, pulse: Pulse) -> ValvePulse | PumpPulse:
    """The O or U frame of a pulse (ValueError from the codec's ranges when sent)."""
    if pulse.voltage_v <= 0.0:
        return ValvePulse(seq, pulse.direction, int(pulse.duration_ms))
    return PumpPulse(seq, pulse.direction, int(round(pulse.voltage_v * MV_PER_V)),
                     int(pulse.duration_ms))


class _Stop(Exception):
    pass


class SerialBackend(Backend):
    kind = "serial"

    def __init__(self, config: SerialConfig, clock_ns: Callable[[], int],
                 open_port: Callable[[str, int], object] = _open_pyserial,
                 monotonic: Callable[[], float] = time.monotonic):
        self.config = config
        self._clock_ns = clock_ns
        self._open_port = open_port
        self._mono = monotonic
        self._on_frame: FrameCallback | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wanted: ActuatorCommand | None = None
        self._pulse: Pulse | None = None          # one pulse waiting to go out
        self._pulses_sent = 0
        self._guard: GuardConfig | None = None
        self._guard_crc: int | None = None
        self._guard_crc_match: bool | None = None
        self._port = None
        # counters (totals over all sessions)
        self._state = "idle"
        self._sessions = 0
        self._reconnects = 0
        self._frames = 0
        self._malformed = 0
        self._naks = 0
        self._timeouts = 0
        self._sent = 0
        self._last_error = ""
        self._firmware = ""
        self._last_frame_wall = float("nan")
        self._link: UnoLink | None = None
        self._base_errors = self._base_naks = self._base_timeouts = self._base_unmatched = 0
        self._timeouts_in_row = 0

    # -- Backend API ----------------------------------------------------------------------
    def start(self, on_frame: FrameCallback) -> None:
        self._on_frame = on_frame
        self._thread = threading.Thread(target=self._run, name="vbs-serial", daemon=True)
        self._thread.start()

    def send(self, command: ActuatorCommand, pulse: Pulse | None = None) -> None:
        with self._lock:
            self._wanted = command
            if pulse is not None:
                self._pulse = pulse

    def health(self) -> LinkHealth:
        with self._lock:
            link = self._link
            errors = self._base_errors + (link.stats.errors if link else 0)
            naks = self._base_naks + (link.stats.naks if link else 0)
            timeouts = self._base_timeouts + (link.stats.timeouts if link else 0)
            unmatched = self._base_unmatched + (link.stats.stale_acks if link else 0)
            since = (self._mono() - self._last_frame_wall) if self._frames else float("inf")
            state = self._state
            connected = state == "streaming" and since <= self.config.link_timeout_s
            return LinkHealth(backend=self.kind, connected=connected, state=state,
                              frames=self._frames, malformed_lines=errors, naks=naks,
                              timeouts=timeouts, unmatched_replies=unmatched,
                              reconnects=self._reconnects,
                              commands_sent=self._sent, last_error=self._last_error,
                              firmware_version=self._firmware, seconds_since_frame=since,
                              guard_config=self._guard, guard_crc=self._guard_crc,
                              guard_crc_match=self._guard_crc_match,
                              pulses_sent=self._pulses_sent)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._close_port()

    # -- I/O thread -------------------------------------------------------------------------
    def _set_state(self, state: str) -> None:
        with self._lock:
            self._state = state

    def _close_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # a vanished device may fail to close
                pass

    def _run(self) -> None:
        delay = self.config.reconnect_initial_s
        while not self._stop.is_set():
            sessions_before = self._sessions
            try:
                self._session()
            except _Stop:
                break
            except Exception as exc:  # any port/protocol failure: reconnect
                with self._lock:
                    self._last_error = f"{type(exc).__name__}: {exc}"
            finally:
                with self._lock:
                    link, self._link = self._link, None
                    if link is not None:
                        self._base_errors += link.stats.errors
                        self._base_naks += link.stats.naks
                        self._base_timeouts += link.stats.timeouts
                        self._base_unmatched += link.stats.stale_acks
                self._close_port()
            if self._stop.is_set():
                break
            self._set_state("disconnected")
            if self._sessions > sessions_before:   # it had streamed: start the backoff again
                delay = self.config.reconnect_initial_s
            self._stop.wait(delay)
            delay = min(2.0 * delay, self.config.reconnect_max_s)
        self._set_state("closed")

    def _on_telemetry(self, t: Telemetry) -> None:
        frame = raw_from_protocol(t, self._clock_ns())
        with self._lock:
            self._frames += 1
            self._last_frame_wall = self._mono()
        if self._on_frame is not None:
            self._on_frame(frame)

    def _check_stop(self) -> None:
        if self._stop.is_set():
            raise _Stop()

    def _configure(self, link: UnoLink) -> None:
        c = self.config
        link.set_watchdog(c.watchdog_ms, c.response_timeout_s)
        link.set_telemetry_period(c.telemetry_period_ms, c.response_timeout_s)

    def _read_guard(self, link: UnoLink, banner: Banner | None) -> None:
        """G after the banner: the firmware's levels and whether they are the profile's."""
        try:
            guard = link.guard_config(self.config.response_timeout_s)
        except (CommandRejected, ValueError, ProtocolError) as exc:
            guard, error = None, f"guard configuration unreadable: {exc}"
        else:
            error = ""
        crc = banner.guard_crc if banner is not None else (guard.crc() if guard else None)
        expected = self.config.expected_guard
        match = None
        if expected is not None:
            match = guard is not None and crc == expected.crc() == guard.crc()
            if not match and not error:
                error = (f"guard CRC mismatch: firmware {crc:02X} ({guard.wire_text().decode()})"
                         f", profile {expected.crc():02X} ({expected.wire_text().decode()})")
        with self._lock:
            self._guard, self._guard_crc, self._guard_crc_match = guard, crc, match
            if error:
                self._last_error = error

    def _session(self) -> None:
        """One connection: open, banner, configure, stream until an error (raises)."""
        c = self.config
        self._set_state("opening")
        self._port = self._open_port(c.port, c.baud)
        link = UnoLink(self._port, on_telemetry=self._on_telemetry,
                                clock=self._mono)
        with self._lock:
            self._link = link
        self._set_state("waiting_banner")
        banner: Banner | None
        try:
            banner = link.wait_for_banner(c.banner_timeout_s)
            fw = banner.firmware_version
        except CommandTimeout:
            link.heartbeat(c.response_timeout_s)   # no banner: a firmware already running?
            banner, fw = None, "unknown (no banner; answered a heartbeat)"
        self._check_stop()
        self._read_guard(link, banner)
        self._configure(link)
        with self._lock:
            self._firmware = fw
            if self._sessions > 0:
                self._reconnects += 1
            self._sessions += 1
            self._state = "streaming"
        applied: ActuatorCommand | None = None   # firmware state unknown: send everything
        banners = link.stats.banners
        last_tx = self._mono()
        retry_at = last_tx
        self._timeouts_in_row = 0
        while True:
            self._check_stop()
            if link.stats.banners != banners:       # the board reset in mid-session
                banners = link.stats.banners
                self._read_guard(link, link.banner)
                self._configure(link)
                applied = None
            with self._lock:
                wanted, pulse = self._wanted, self._pulse
            now = self._mono()
            if wanted is not None and wanted != applied and now >= retry_at:
                applied = self._apply(link, wanted, applied)
                last_tx = self._mono()
                if applied is None:                  # refused or lost: retry, not spam
                    retry_at = last_tx + c.heartbeat_period_s
            elif pulse is not None:
                with self._lock:
                    self._pulse = None
                self._send_pulse(link, pulse)
                last_tx = self._mono()
            elif now - last_tx >= c.heartbeat_period_s:
                self._request(link, Heartbeat(link.next_seq()))
                last_tx = self._mono()
            else:
                link.poll()

    def _request(self, link: UnoLink, command: Command) -> bool:
        """One request/response; a NAK or a lost reply is counted (by the link) and reported,
        not raised; ``MAX_TIMEOUTS_IN_ROW`` lost replies in a row end the session."""
        try:
            link.request(command, self.config.response_timeout_s)
        except CommandRejected as exc:
            with self._lock:
                self._last_error = str(exc)
            return False
        except CommandTimeout as exc:
            self._timeouts_in_row += 1
            with self._lock:
                self._last_error = str(exc)
            if self._timeouts_in_row >= MAX_TIMEOUTS_IN_ROW:
                raise
            return False
        self._timeouts_in_row = 0
        with self._lock:
            self._sent += 1
        return True

    def _send_pulse(self, link: UnoLink, pulse: Pulse) -> None:
        """Once: a refused, invalid or unanswered pulse is reported, not resent."""
        try:
            frame = pulse_frame(link.next_seq(), pulse)
        except (TypeError, ValueError) as exc:
            with self._lock:
                self._last_error = f"pulse {pulse}: {exc}"
            return
        if self._request_checked(link, frame):
            with self._lock:
                self._pulses_sent += 1

    def _request_checked(self, link: UnoLink, command: Command) -> bool:
        try:
            return self._request(link, command)
        except ValueError as exc:                    # the codec refuses what is out of range
            with self._lock:
                self._last_error = f"{command}: {exc}"
            return False

    def _apply(self, link: UnoLink, new: ActuatorCommand,
               old: ActuatorCommand | None) -> ActuatorCommand | None:
        """The drop-weight release first (D, once acknowledged; again after a reconnect),
        then the pump off if it stops or turns, then the valves, then the pump on."""
        if new.release_drop_weight and (old is None or not old.release_drop_weight) and \
                not self._request(link, DropWeightRelease(link.next_seq())):
            return None
        mv = int(round(new.pump_voltage_v * MV_PER_V)) if new.pump_direction else 0
        pump_changes = old is None or (old.pump_direction, old.pump_voltage_v) != (
            new.pump_direction, new.pump_voltage_v)
        valves_change = old is None or (old.fill_valve_open, old.drain_valve_open) != (
            new.fill_valve_open, new.drain_valve_open)
        ok = True
        if pump_changes and (old is None or old.pump_direction != 0) and (
                new.pump_direction == 0 or old is None
                or old.pump_direction != new.pump_direction or valves_change):
            ok &= self._request(link, SetPump(link.next_seq(), 0, 0))
        if valves_change:
            ok &= self._request(link, SetValves(link.next_seq(), new.fill_valve_open,
                                                new.drain_valve_open))
        if pump_changes and new.pump_direction != 0:
            ok &= self._request(link, SetPump(link.next_seq(), new.pump_direction, mv))
        return new if ok else None
