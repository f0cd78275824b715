"""The twin: the Uno firmware's logic (firmware/vbs_firmware.ino) as a Python model.

Same decisions as the firmware, on an integer millisecond clock: command parsing results
(the codec is the firmware's parser), ACK values, NAK REFUSED, the idle-P/V rule, timed
pulses on the 1 kHz tick, the signed net flow count, the depth guard with its persistence
filter, the link-loss drain, GUARD_DRAIN, SAFE_HOLD, the drop-weight release (release_latch)
and the telemetry fields. `vbs_sim.simulated_uno.SimulatedUno` (the sim backend's Uno) runs it;
tests/test_firmware_conformance.py drives the same scripted inputs into it and into the
compiled firmware in simavr and compares.

    model = FirmwareModel(guard, adc=lambda n: [412] * n)   # adc: n single conversions
    banner = model.boot(0)                  # takes its first guard reading
    reply = model.handle(ValvePulse(1, 1, 12), now_ms=5)    # Ack / Nak (or handle_line)
    model.advance(40)                       # run the clock: pulse edges, autonomy
    model.flow(3, now_ms=40)                # 3 hall pulses (signed by the actuators)
    frame = model.telemetry(100)            # a 16x reading, then the T frame's fields

The caller advances time monotonically and splits its own steps at `next_event_ms()` (an
actuator changes by itself, or a guard reading is due) to see every edge at its millisecond.

A pulse armed at t has its first edge on the firmware's tick at t + 1 and its edges N ms
apart; its loop (guard reading every GUARD_SAMPLE_MS, the autonomy update) runs at every
millisecond in between. Standard library only.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from vbs_uno.board import OVERSAMPLE, PUMP_MV_MAX, PUMP_SUPPLY_MV, pump_pwm_for_mv
from vbs_uno.codec import frame_line, parse_command, wire_fields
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
    SampleRequest,
    SetPump,
    SetTelemetryPeriod,
    SetValves,
    SetWatchdog,
    Telemetry,
    ValvePulse,
)
from vbs_uno.guard import GuardConfig
from vbs_uno.protocol import (
    FIRMWARE_VERSION,
    GUARD_SAMPLE_MS,
    PROTOCOL_VERSION,
    TELEMETRY_PERIOD_MS_DEFAULT,
    U32_MAX,
    VALVE_SETTLE_MS,
    WATCHDOG_MS_DEFAULT,
    Autonomy,
    GuardLevel,
    PulseState,
    Reason,
)
from vbs_uno.release_latch import ReleaseLatch

I32_MOD = 1 << 32
AdcSampler = Callable[[int], list[int]]   # n single analogRead(A0) conversions


def _wrap_i32(value: int) -> int:
    value %= I32_MOD
    return value - I32_MOD if value >= I32_MOD // 2 else value


@dataclass
class _Since:
    """How long a condition on the readings has held (the persistence filter)."""

    on: bool = False
    ms: int = 0

    def track(self, condition: bool, now_ms: int) -> None:
        if not condition:
            self.on = False
        elif not self.on:
            self.on, self.ms = True, now_ms

    def held(self, now_ms: int, persist_ms: int) -> bool:
        return self.on and now_ms - self.ms >= persist_ms

    def expires_ms(self, persist_ms: int) -> int | None:
        return self.ms + persist_ms if self.on else None


@dataclass(frozen=True)
class Outputs:
    """What the firmware's pins drive."""

    pump_direction: int      # -1 / 0 / +1 (0 when the pump is off)
    pump_pwm: int            # Timer0 compare value, 0 when off
    fill_open: bool
    drain_open: bool
    drop_weight_released: bool = False   # PIN_DROP_WEIGHT HIGH (latched)


class FirmwareModel:
    """One Uno running firmware 0.3.0 (see the module doc)."""

    def __init__(self, guard: GuardConfig, adc: AdcSampler, *,
                 supply_mv: int = PUMP_SUPPLY_MV, oversample: int = OVERSAMPLE,
                 watchdog_ms: int = WATCHDOG_MS_DEFAULT, reset_flags: int = 1):
        self.guard_config = guard
        self.adc = adc
        self.supply_mv = supply_mv
        self.oversample = oversample
        self.reset_flags = reset_flags
        self.watchdog_ms = watchdog_ms
        self.telemetry_period_ms = TELEMETRY_PERIOD_MS_DEFAULT
        self.now_ms = 0
        # actuators
        self.pump_direction = 0
        self.pump_pwm = 0
        self.fill_open = False
        self.drain_open = False
        # flow
        self.flow_pulses = 0
        self.net_flow_pulses = 0
        self.last_flow_ms = 0
        # pulse: the edges still to come, [(t_ms, action)], and what it is
        self.pulse = PulseState.NONE
        self._pulse_dir = 0
        self._edges: list[tuple[int, str]] = []
        # autonomy
        self.autonomy = Autonomy.HOST
        self.rejected_commands = 0
        self.telemetry_seq = 0
        self.last_valid_ms = 0
        self._drain_start_ms = 0
        self._drain_pump_ms = 0
        self._drain_pump_on = False
        self._hold_surfaced = False
        # guard
        self.guard_level = GuardLevel.OK
        self.fill_floor = False
        self.last_reading_ms = 0
        self.last_reading: tuple[int, int] = (0, oversample)   # (sum, samples)
        self._warn, self._critical = _Since(), _Since()
        self._shallow, self._surface, self._submerged = _Since(), _Since(), _Since()
        self.release = ReleaseLatch(guard)

    # --- boot ---------------------------------------------------------------------------
    def boot(self, now_ms: int = 0) -> Banner:
        """setup(): idle outputs, the first guard reading, the banner."""
        self.now_ms = now_ms
        self._reading(now_ms)
        self.last_valid_ms = self.last_flow_ms = now_ms
        return self.banner()

    def banner(self) -> Banner:
        return Banner(FIRMWARE_VERSION, PROTOCOL_VERSION, self.reset_flags, self.supply_mv,
                      self.oversample, self.guard_config.crc())

    # --- outputs --------------------------------------------------------------------------
    @property
    def outputs(self) -> Outputs:
        return Outputs(self.pump_direction, self.pump_pwm, self.fill_open, self.drain_open,
                       self.release.released)

    @property
    def flow_sign(self) -> int:
        """+1 / -1 / 0 that each flow pulse adds to the net count now."""
        if self.pump_direction:
            return self.pump_direction
        if self.fill_open != self.drain_open:
            return 1 if self.fill_open else -1
        return 0

    @property
    def failsafe_active(self) -> bool:
        return self.autonomy != Autonomy.HOST

    def _set_pump(self, direction: int, pwm: int) -> None:
        self.pump_direction = direction if pwm else 0
        self.pump_pwm = pwm if self.pump_direction else 0

    def _set_valves(self, fill_open: bool, drain_open: bool) -> None:
        self.fill_open, self.drain_open = bool(fill_open), bool(drain_open)

    def _set_idle(self) -> None:
        self._set_pump(0, 0)
        self._set_valves(False, False)

    # --- pulses -------------------------------------------------------------------------
    def _cancel_pulse(self) -> None:
        if self.pulse != PulseState.NONE:
            self.pulse, self._edges = PulseState.NONE, []
            self._set_idle()

    def _start_pulse(self, kind: PulseState, direction: int, ms: int, pwm: int,
                     now_ms: int) -> None:
        self._cancel_pulse()
        self._set_idle()
        fill, drain = direction > 0, direction < 0
        t = now_ms + 1                      # the next 1 kHz tick
        if kind == PulseState.VALVE:
            self._edges = [(t, ("valves", fill, drain)), (t + ms, ("valves", False, False))]
        else:
            self._edges = [(t, ("valves", fill, drain)),
                           (t + VALVE_SETTLE_MS, ("pump", direction, pwm)),
                           (t + VALVE_SETTLE_MS + ms, ("pump", 0, 0)),
                           (t + 2 * VALVE_SETTLE_MS + ms, ("valves", False, False))]
        self.pulse, self._pulse_dir = kind, direction

    def _pulse_edge(self, action) -> None:
        if action[0] == "valves":
            self._set_valves(action[1], action[2])
        else:
            self._set_pump(action[1], action[2])

    # --- flow -----------------------------------------------------------------------------
    def flow(self, pulses: int, now_ms: int) -> None:
        """`pulses` hall pulses (falling edges on D2) at now_ms, signed by the actuators."""
        if pulses <= 0:
            return
        self.flow_pulses = (self.flow_pulses + pulses) & U32_MAX
        self.net_flow_pulses = _wrap_i32(self.net_flow_pulses + self.flow_sign * pulses)
        self.last_flow_ms = now_ms

    # --- guard ----------------------------------------------------------------------------
    def _surfaced(self, now_ms: int) -> bool:
        return self._surface.held(now_ms, self.guard_config.persist_ms)

    def _reading(self, now_ms: int) -> tuple[int, int]:
        counts = self.adc(self.oversample)
        total, n = int(sum(counts)), self.oversample
        self.guard_reading(total, n, now_ms)
        return total, n

    def guard_reading(self, total: int, n: int, now_ms: int) -> None:
        """One 16x reading of A0 (n conversions summing to total): levels with persistence."""
        cfg, persist = self.guard_config, self.guard_config.persist_ms
        self.last_reading_ms, self.last_reading = now_ms, (total, n)
        past_warn = total >= cfg.warn_counts * n
        self._warn.track(past_warn, now_ms)
        self._critical.track(total >= cfg.critical_counts * n, now_ms)
        self._shallow.track(not past_warn, now_ms)
        at_surface = total <= cfg.surface_counts * n
        self._surface.track(at_surface, now_ms)
        self._submerged.track(not at_surface, now_ms)
        self.fill_floor = total >= cfg.fill_floor_counts * n
        if self._critical.held(now_ms, persist):
            self.guard_level = GuardLevel.CRITICAL
        elif self.guard_level == GuardLevel.OK and self._warn.held(now_ms, persist):
            self.guard_level = GuardLevel.WARNING
        elif self.guard_level != GuardLevel.OK and self._shallow.held(now_ms, persist):
            self.guard_level = GuardLevel.OK
        self.release.reading(total, n, now_ms, self.autonomy == Autonomy.GUARD_DRAIN)
        if self.fill_floor and self.autonomy == Autonomy.HOST:
            self._stop_fills()

    def _stop_fills(self) -> None:
        if self.pulse != PulseState.NONE and self._pulse_dir > 0:
            self._cancel_pulse()
        if self.pump_direction > 0:
            self._set_pump(0, 0)
        if self.fill_open:
            self._set_valves(False, self.drain_open)

    # --- autonomy -------------------------------------------------------------------------
    def _set_autonomy(self, autonomy: Autonomy) -> None:
        self.autonomy = Autonomy(autonomy)

    def _begin_drain(self, kind: Autonomy, now_ms: int) -> None:
        draining = self.autonomy in (Autonomy.LINK_LOSS_DRAIN, Autonomy.GUARD_DRAIN)
        self._set_autonomy(kind)
        if draining:
            return
        self._cancel_pulse()
        self._set_pump(0, 0)
        self._set_valves(False, True)
        self._drain_start_ms = now_ms
        self._drain_pump_on = False

    def _end_drain(self, next_state: Autonomy, now_ms: int) -> None:
        self._set_idle()
        self._drain_pump_on = False
        self._hold_surfaced = next_state == Autonomy.SAFE_HOLD and self._surfaced(now_ms)
        self._set_autonomy(next_state)

    def _autonomy_update(self, now_ms: int) -> None:
        cfg = self.guard_config
        silent = now_ms - self.last_valid_ms >= self.watchdog_ms
        a = self.autonomy
        if self.guard_level == GuardLevel.CRITICAL and a in (Autonomy.HOST,
                                                             Autonomy.LINK_LOSS_DRAIN):
            self._begin_drain(Autonomy.GUARD_DRAIN, now_ms)
        elif a == Autonomy.HOST and silent:
            if self._surfaced(now_ms):
                self._end_drain(Autonomy.SAFE_HOLD, now_ms)
            else:
                self._begin_drain(Autonomy.LINK_LOSS_DRAIN, now_ms)
        elif (a == Autonomy.SAFE_HOLD and self._hold_surfaced
              and self._submerged.held(now_ms, cfg.persist_ms)):
            self._begin_drain(Autonomy.LINK_LOSS_DRAIN, now_ms)
        a = self.autonomy
        if a not in (Autonomy.LINK_LOSS_DRAIN, Autonomy.GUARD_DRAIN):
            return
        if not self._drain_pump_on and now_ms - self._drain_start_ms >= VALVE_SETTLE_MS:
            self._set_pump(-1, pump_pwm_for_mv(PUMP_MV_MAX, self.supply_mv))
            self._drain_pump_on, self._drain_pump_ms = True, now_ms
        if a == Autonomy.GUARD_DRAIN and self.guard_level == GuardLevel.OK:
            self._end_drain(Autonomy.HOST, now_ms)
        elif a == Autonomy.LINK_LOSS_DRAIN and self._surfaced(now_ms):
            self._end_drain(Autonomy.SAFE_HOLD, now_ms)
        elif (self._drain_pump_on and now_ms - self._drain_pump_ms >= cfg.dry_ms
              and now_ms - self.last_flow_ms >= cfg.dry_ms):
            self._end_drain(Autonomy.SAFE_HOLD, now_ms)

    # --- the clock ------------------------------------------------------------------------
    def next_event_ms(self) -> int:
        """The next time after now at which the firmware changes something by itself (a
        pulse edge, an autonomy step, a persistence or watchdog expiry) or takes a guard
        reading (there is always the next reading)."""
        cfg, now = self.guard_config, self.now_ms
        times = [self.last_reading_ms + GUARD_SAMPLE_MS]
        if self._edges:
            times.append(self._edges[0][0])
        a = self.autonomy
        if a == Autonomy.HOST:
            times.append(self.last_valid_ms + self.watchdog_ms)
        if a in (Autonomy.LINK_LOSS_DRAIN, Autonomy.GUARD_DRAIN):
            if not self._drain_pump_on:
                times.append(self._drain_start_ms + VALVE_SETTLE_MS)
            else:
                times.append(max(self._drain_pump_ms, self.last_flow_ms) + cfg.dry_ms)
        for since in (self._surface, self._submerged):
            if (t := since.expires_ms(cfg.persist_ms)) is not None:
                times.append(t)
        future = [t for t in times if t > now]
        return min(future) if future else now + 1

    def advance(self, to_ms: int) -> None:
        """Run the firmware from now to `to_ms` (pulse ticks, guard readings every
        GUARD_SAMPLE_MS through `adc`, the autonomy update at every event)."""
        if to_ms < self.now_ms:
            raise ValueError(f"time goes forward: {to_ms} < {self.now_ms}")
        while True:
            t = self.next_event_ms()
            if t > to_ms:
                break
            self._at(t)
        self._at(to_ms)

    def _at(self, now_ms: int) -> None:
        """One pass at now_ms: the tick's pulse edges, then the loop."""
        self.now_ms = now_ms
        while self._edges and self._edges[0][0] <= now_ms:
            _, action = self._edges.pop(0)
            self._pulse_edge(action)
            if not self._edges:
                self.pulse = PulseState.NONE
        if now_ms - self.last_reading_ms >= GUARD_SAMPLE_MS:
            self._reading(now_ms)
        self._autonomy_update(now_ms)

    # --- commands -------------------------------------------------------------------------
    def handle_line(self, line: bytes, now_ms: int) -> Ack | Nak:
        """A command line arriving at now_ms, answered as the firmware answers it."""
        self.advance(now_ms)
        parsed = parse_command(line)
        if isinstance(parsed, ProtocolError):
            self.rejected_commands = (self.rejected_commands + 1) & U32_MAX
            return Nak(parsed.seq, parsed.reason)
        reply = self._handle(parsed, now_ms)
        self._autonomy_update(now_ms)
        return reply

    def handle(self, command: Command, now_ms: int) -> Ack | Nak:
        """A command frame; range checks as the firmware's parser (an out-of-range frame is
        NAKed as its line would be)."""
        type_char, fields = wire_fields(command)
        return self.handle_line(frame_line(type_char, fields), now_ms)

    @staticmethod
    def _is_fill(c: Command) -> bool:
        if isinstance(c, SetPump | ValvePulse | PumpPulse):
            return c.direction > 0
        return isinstance(c, SetValves) and c.fill_open

    def _handle(self, c: Command, now_ms: int) -> Ack | Nak:
        self.last_valid_ms = now_ms          # a well-formed command: the host is alive
        actuation = isinstance(c, SetPump | SetValves | ValvePulse | PumpPulse)
        if (actuation and self.autonomy == Autonomy.GUARD_DRAIN) or (
                self._is_fill(c) and self.fill_floor):
            self.rejected_commands = (self.rejected_commands + 1) & U32_MAX
            return Nak(c.seq, Reason.REFUSED)
        if self.autonomy in (Autonomy.LINK_LOSS_DRAIN, Autonomy.SAFE_HOLD):
            self._end_drain(Autonomy.HOST, now_ms)
        idle = (isinstance(c, SetPump) and c.direction == 0) or (
            isinstance(c, SetValves) and not c.fill_open and not c.drain_open)
        keep_pulse = self.pulse != PulseState.NONE and idle
        if isinstance(c, SetPump):
            pwm = pump_pwm_for_mv(c.voltage_mv, self.supply_mv) if c.direction else 0
            if not keep_pulse:
                self._cancel_pulse()
                self._set_pump(c.direction, pwm)
            return Ack(c.seq, "P", (pwm,))
        if isinstance(c, SetValves):
            if not keep_pulse:
                self._cancel_pulse()
                self._set_valves(c.fill_open, c.drain_open)
            return Ack(c.seq, "V")
        if isinstance(c, ValvePulse):
            self._start_pulse(PulseState.VALVE, c.direction, c.ms, 0, now_ms)
            return Ack(c.seq, "O")
        if isinstance(c, PumpPulse):
            pwm = pump_pwm_for_mv(c.voltage_mv, self.supply_mv)
            self._start_pulse(PulseState.PUMP, c.direction, c.ms, pwm, now_ms)
            return Ack(c.seq, "U", (pwm,))
        if isinstance(c, SetTelemetryPeriod):
            self.telemetry_period_ms = c.period_ms
            return Ack(c.seq, "R")
        if isinstance(c, SetWatchdog):
            self.watchdog_ms = c.timeout_ms
            return Ack(c.seq, "W")
        if isinstance(c, Heartbeat):
            return Ack(c.seq, "H", (self.watchdog_ms, self.telemetry_period_ms))
        if isinstance(c, SampleRequest):
            counts = [int(v) for v in self.adc(c.count)]
            return Ack(c.seq, "S", (c.count, sum(counts), min(counts), max(counts)))
        if isinstance(c, GuardRequest):
            return Ack(c.seq, "G", (*self.guard_config.wire_values(), self.guard_config.crc()))
        if isinstance(c, DropWeightRelease):
            return Ack(c.seq, "D", (int(self.release.command(now_ms)),))
        raise TypeError(f"not a command: {c!r}")

    # --- telemetry ------------------------------------------------------------------------
    def telemetry(self, now_ms: int) -> Telemetry:
        """A T frame at now_ms: a fresh 16x reading (which the guard sees too), then the
        fields."""
        self.advance(now_ms)
        total, n = self._reading(now_ms)
        self._autonomy_update(now_ms)
        frame = Telemetry(self.telemetry_seq & U32_MAX, now_ms & U32_MAX, total, n,
                          self.flow_pulses, self.net_flow_pulses, self.pump_pwm,
                          self.pump_direction, self.fill_open, self.drain_open,
                          int(self.autonomy), int(self.guard_level), int(self.pulse),
                          self.rejected_commands, int(self.release.state))
        self.telemetry_seq += 1
        return frame
