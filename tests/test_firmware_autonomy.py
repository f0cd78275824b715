"""The firmware's autonomy, depth guard and timed pulses, proven on the compiled firmware in
simavr, driven in lockstep (exact simulated time, faster than real time), some with the plant
in the loop (vbs_sim.plant.Plant through vbs_drivers.hil_uno's pin mapping):

- the host goes silent at depth: the firmware drains with the pump until the surface;
- the guard drains past critical whatever the host sends, and refuses fills below the floor;
- a pulse of N ms is N ms of pin activity; an idle P/V does not cancel it;
- a vehicle resting at the surface or holding at depth triggers nothing (noisy A0).
"""
from __future__ import annotations

import firmware_fixtures
import pytest
from vbs_drivers.hil_uno import (
    BridgeConfig,
    actuator_command_from_pins,
    adc_input_v,
    flow_pulse_rate_hz,
)
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile
from vbs_sim.sensors import PressureTransducer
from vbs_sim.uno_guard import guard_config
from vbs_uno.frames import (
    Ack,
    GuardRequest,
    Heartbeat,
    Nak,
    PumpPulse,
    SampleRequest,
    SetPump,
    SetTelemetryPeriod,
    SetValves,
    SetWatchdog,
    ValvePulse,
)
from vbs_uno.protocol import (
    PULSE_MS_MAX,
    VALVE_SETTLE_MS,
    WATCHDOG_MS_DEFAULT,
    Autonomy,
    GuardLevel,
    PulseState,
    Reason,
)

from vbs_uno import board

pytestmark = pytest.mark.firmware
avr_build = firmware_fixtures.avr_build
lockstep = firmware_fixtures.lockstep

PROFILE = load_profile("standalone_vbs")
GUARD = guard_config(PROFILE)
NOISE_V = PROFILE.sensor.transducer.noise_std_v
RATED_M = PROFILE.limits.rated_depth_m
GUARD_FLOOR_M = PROFILE.limits.guard_fill_floor_depth_m
GUARD_CRITICAL_M = PROFILE.limits.guard_critical_depth_m
TRANSDUCER = PressureTransducer.from_profile(PROFILE)
PUMP_MAX_PWM = board.pump_pwm_for_mv(board.PUMP_MV_MAX)
# simavr's converter: floor(mV * 1023 / 5000); the middle of a count's bin, in volts
SIMAVR_COUNTS_MAX = 1023


def volts_for_counts(counts: float) -> float:
    return round((counts + 0.5) * board.ADC_REFERENCE_MV / SIMAVR_COUNTS_MAX) / 1000.0


def volts_at_depth(depth_m: float) -> float:
    sea = PROFILE.sea
    return TRANSDUCER.ideal_voltage_v(sea.atmospheric_pressure_pa
                                      + sea.density_kgpm3 * sea.gravity_mps2 * depth_m)


def autonomy_log(rig) -> list[tuple[int, Autonomy]]:
    """(uno_time_ms, state) at every change of the telemetry's autonomy field."""
    out, last = [], None
    for t in rig.telemetry:
        if t.autonomy != last:
            out.append((t.uno_time_ms, Autonomy(t.autonomy)))
            last = t.autonomy
    return out


class PlantLoop:
    """The plant on the emulated pins, stepped with the firmware in lockstep: A0 = the
    transducer output (the harness adds the profile's noise at every conversion), D2 = hall
    pulses of the water that moved, the pins -> the plant's pump and valves."""

    def __init__(self, rig, depth_m: float, excess_kg: float, step_ms: float = 20.0):
        self.rig, self.step_ms = rig, step_ms
        self.plant = Plant(PROFILE, initial_depth_m=depth_m,
                           initial_water_mass_kg=PROFILE.neutral_water_mass_kg + excess_kg,
                           seed=3)
        self.bridge = BridgeConfig.from_profile(PROFILE)
        self.max_depth_m = depth_m
        self.rate_hz = 0.0
        self.adc_mv = None
        self.pump_on_s = 0.0     # [s] the plant's pump ran draining at >= 13.9 V
        rig.board.set_adc0_noise(NOISE_V)
        self._feed(0.0)

    def _feed(self, volume_change_m3: float) -> None:
        s = self.plant.state
        volts = adc_input_v(self.plant.transducer.ideal_voltage_v(s.sea_pressure_pa),
                            self.bridge)
        if round(volts * 1000) != self.adc_mv:
            self.adc_mv = round(volts * 1000)
            self.rig.board.set_adc0_voltage(volts)
        rate = flow_pulse_rate_hz(volume_change_m3, self.step_ms / 1000.0, self.bridge)
        if abs(rate - self.rate_hz) > 1e-6:
            self.rig.board.set_flow_rate_hz(rate)
            self.rate_hz = rate

    def run(self, seconds: float, host=None, stop=None) -> None:
        """Run; host(self) is called every step (the test's host), stop(self) ends early."""
        steps = round(seconds * 1000.0 / self.step_ms)
        for _ in range(steps):
            pins = self.rig.step(self.step_ms)
            cmd = actuator_command_from_pins(pins, board.PUMP_SUPPLY_MV / 1000.0)
            before = self.plant.state.water_volume_m3
            self.plant.step(self.step_ms / 1000.0, cmd)
            if cmd.pump_direction < 0 and cmd.pump_voltage_v >= 13.9:
                self.pump_on_s += self.step_ms / 1000.0
            self.max_depth_m = max(self.max_depth_m, self.plant.state.depth_m)
            self._feed(self.plant.state.water_volume_m3 - before)
            if host is not None:
                host(self)
            if stop is not None and stop(self):
                return


def test_host_silent_at_depth_firmware_drains_with_the_pump_to_the_surface(lockstep):
    """The vehicle, 1 kg heavy at 40 m, loses its host: after the watchdog the firmware opens
    the drain, runs the pump at full voltage (an open valve alone drains only near the
    surface), stops the descent and brings the vehicle to the surface, then holds."""
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 100))
    loop = PlantLoop(rig, depth_m=40.0, excess_kg=1.0)
    loop.run(400.0, stop=lambda lp: (rig.telemetry and rig.telemetry[-1].autonomy == Autonomy.SAFE_HOLD
                                     and lp.plant.state.depth_m < 0.1))
    log = autonomy_log(rig)
    states = [s for _, s in log]
    assert states[:3] == [Autonomy.HOST, Autonomy.LINK_LOSS_DRAIN, Autonomy.SAFE_HOLD], log
    t_loss = log[1][0]
    # the watchdog counts from the last valid command (the R above, at ~5 ms)
    assert WATCHDOG_MS_DEFAULT <= t_loss <= WATCHDOG_MS_DEFAULT + 150, log
    s = loop.plant.state
    print(f"link-loss drain from 40 m, +1 kg: max depth {loop.max_depth_m:.2f} m, surfaced "
          f"(depth {s.depth_m:.2f} m) at t = {rig.t_ms / 1000:.1f} s, SAFE_HOLD at "
          f"{log[2][0] / 1000:.1f} s, pump {loop.pump_on_s:.1f} s at 14 V, tank "
          f"{s.water_mass_kg:.2f} kg")
    assert s.depth_m < 0.1, f"not at the surface: {s.depth_m:.2f} m"
    assert loop.max_depth_m < RATED_M
    assert loop.pump_on_s > 10.0               # the pump did the work, not the open valve
    drain_frames = [t for t in rig.telemetry if t.autonomy == Autonomy.LINK_LOSS_DRAIN
                    and t.pump_pwm]
    assert drain_frames and all((t.pump_direction, t.pump_pwm, t.fill_valve_open,
                                 t.drain_valve_open) == (-1, PUMP_MAX_PWM, False, True)
                                for t in drain_frames)
    assert drain_frames[-1].net_flow_pulses < 0      # water went out
    last = rig.telemetry[-1]
    assert (last.pump_pwm, last.fill_valve_open, last.drain_valve_open) == (0, False, False)
    # a host that comes back takes over: pump off, valves closed, its command applies
    assert isinstance(rig.send(Heartbeat(2)), Ack)
    rig.step(150)
    assert rig.telemetry[-1].autonomy == Autonomy.HOST


def test_guard_drains_past_critical_whatever_the_host_sends(lockstep):
    """Below the fill floor, slightly heavy and sinking, with a host that asks to fill and
    to stop the pump (fill valve open, pump filling, pump off, valves closed in turn): the
    firmware refuses the fills, drains with the pump once past critical for the persistence
    time (refusing every actuation while it drains) and hands back to the host above the
    warning level. The vehicle turns a few metres past the critical depth (the pump's head
    is nearly spent at 62 m: /work/plan/exp/stopping.py's table)."""
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 100))
    loop = PlantLoop(rig, depth_m=GUARD_FLOOR_M + 0.2, excess_kg=0.08)
    replies: list[tuple[float, float, object, Ack | Nak]] = []   # (t_ms, depth, cmd, reply)
    seq, steps, host_again = [10], [0], []

    def hostile_host(lp: PlantLoop) -> None:
        steps[0] += 1
        if steps[0] % 10:                             # a command every 200 ms
            return
        seq[0] += 1
        cmd = (SetValves(seq[0], True, False), SetPump(seq[0], +1, 12000),
               SetPump(seq[0], 0, 0), SetValves(seq[0], False, False))[seq[0] % 4]
        replies.append((rig.t_ms, lp.plant.state.depth_m, cmd, rig.send(cmd)))

    def back_to_host_for_3_s(lp: PlantLoop) -> bool:
        t = rig.telemetry[-1] if rig.telemetry else None
        if t is not None and t.autonomy == Autonomy.HOST and any(
                x.autonomy == Autonomy.GUARD_DRAIN for x in rig.telemetry):
            host_again.append(t.uno_time_ms)
            return t.uno_time_ms - host_again[0] >= 3000
        return False

    loop.run(300.0, host=hostile_host, stop=back_to_host_for_3_s)
    log = autonomy_log(rig)
    states = [s for _, s in log]
    print(f"guard: start {GUARD_FLOOR_M + 0.2:.1f} m +0.08 kg, max depth "
          f"{loop.max_depth_m:.2f} m; autonomy (ms, state) {log}")
    assert states == [Autonomy.HOST, Autonomy.GUARD_DRAIN, Autonomy.HOST], log
    assert loop.max_depth_m < GUARD_CRITICAL_M + 3.0, loop.max_depth_m
    drain_start, drain_end = log[1][0], log[2][0]
    refused_in_drain = 0
    for t_ms, depth, cmd, reply in replies:
        fill = getattr(cmd, "fill_open", False) or getattr(cmd, "direction", 0) > 0
        if fill and depth > GUARD_FLOOR_M + 0.15:    # a count either side of the floor
            assert reply == Nak(cmd.seq, Reason.REFUSED), (depth, cmd, reply)
        if drain_start + 100 < t_ms < drain_end - 100:   # telemetry is 100 ms coarse
            assert reply == Nak(cmd.seq, Reason.REFUSED), (t_ms, cmd, reply)
            refused_in_drain += not fill
    assert refused_in_drain >= 4                      # pump off / valves closed refused too
    # while it drained, nothing the host sent was applied
    drain = [t for t in rig.telemetry if drain_start + 100 < t.uno_time_ms < drain_end]
    assert drain and all((t.pump_direction, t.pump_pwm, t.fill_valve_open, t.drain_valve_open)
                         == (-1, PUMP_MAX_PWM, False, True) for t in drain[1:])
    assert {t.guard for t in rig.telemetry} >= {GuardLevel.WARNING, GuardLevel.CRITICAL}
    assert rig.telemetry[-1].guard == GuardLevel.OK
    assert loop.plant.state.heave_velocity_mps < 0.0      # rising when handed back


def test_fill_refused_at_the_floor_and_a_running_fill_stopped(lockstep):
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 20))
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.fill_floor_counts - 2))
    rig.step(150)
    assert isinstance(rig.send(SetValves(2, True, False)), Ack)
    assert isinstance(rig.send(SetPump(3, +1, 12000)), Ack)
    rig.step(50)
    assert rig.pins.fill_open and rig.pins.pump_duty > 0
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.fill_floor_counts))
    rig.step(150)                                    # one guard reading later at most
    assert not rig.pins.fill_open and rig.pins.pump_duty == 0.0
    for cmd in (SetValves(4, True, False), SetPump(5, +1, 9000), ValvePulse(6, +1, 10),
                PumpPulse(7, +1, 12000, 10)):
        assert rig.send(cmd) == Nak(cmd.seq, Reason.REFUSED), cmd
    # draining and idle commands are still the host's
    for cmd in (SetValves(8, False, True), SetPump(9, -1, 12000), ValvePulse(10, -1, 10),
                SetPump(11, 0, 0), SetValves(12, False, False)):
        assert isinstance(rig.send(cmd), Ack), cmd
    rig.step(100)
    t = rig.telemetry[-1]
    assert (t.autonomy, t.guard) == (Autonomy.HOST, GuardLevel.OK)
    assert t.rejected_commands == 4


def test_guard_levels_need_persistence_and_critical_drains_until_back_above_warning(lockstep):
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 20))
    hb = iter(range(100, 10000))

    def host(r):                                      # a live host: heartbeats
        r.send(Heartbeat(next(hb)))

    # a spike past critical shorter than the persistence triggers nothing
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.critical_counts + 3))
    rig.run(GUARD.persist_ms - 300, on_step=host)
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.warn_counts - 3))
    rig.run(1000, on_step=host)
    assert {(t.autonomy, t.guard) for t in rig.telemetry} == {(Autonomy.HOST, GuardLevel.OK)}
    # held past critical: CRITICAL and GUARD_DRAIN within the persistence (+ a reading)
    start = rig.telemetry[-1].uno_time_ms
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.critical_counts + 3))
    rig.run(GUARD.persist_ms + 400, on_step=host)
    drain = next(t for t in rig.telemetry if t.autonomy == Autonomy.GUARD_DRAIN)
    assert drain.guard == GuardLevel.CRITICAL
    assert GUARD.persist_ms <= drain.uno_time_ms - start <= GUARD.persist_ms + 150
    assert rig.send(SetValves(500, False, True)) == Nak(500, Reason.REFUSED)
    assert rig.send(SetPump(501, 0, 0)) == Nak(501, Reason.REFUSED)
    assert isinstance(rig.send(GuardRequest(502)), Ack)        # non-actuation answered
    # back between warning and critical: still draining (not above warning yet)
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.warn_counts + 1))
    rig.board.set_flow_rate_hz(30.0)                 # water moves: not dry
    rig.run(GUARD.persist_ms + 500, on_step=host)
    assert rig.telemetry[-1].autonomy == Autonomy.GUARD_DRAIN
    # above warning for the persistence: pump off, valves closed, the host's again
    back = rig.telemetry[-1].uno_time_ms
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.warn_counts - 2))
    rig.run(GUARD.persist_ms + 400, on_step=host)
    host_again = next(t for t in rig.telemetry
                      if t.uno_time_ms > back and t.autonomy == Autonomy.HOST)
    assert host_again.guard == GuardLevel.OK
    assert (host_again.pump_pwm, host_again.fill_valve_open, host_again.drain_valve_open) == (
        0, False, False)
    assert isinstance(rig.send(SetValves(900, False, True)), Ack)


def test_guard_drain_stops_when_the_pump_runs_dry(lockstep):
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 50))
    rig.send(SetWatchdog(2, 20000))       # then a silent host: the guard alone acts
    rig.board.set_adc0_voltage(volts_for_counts(GUARD.critical_counts + 5))
    rig.run(GUARD.persist_ms + 200)
    log = autonomy_log(rig)
    assert [s for _, s in log][:2] == [Autonomy.HOST, Autonomy.GUARD_DRAIN], log
    rig.run(VALVE_SETTLE_MS + GUARD.dry_ms + 300)     # no flow pulse: dry
    log = autonomy_log(rig)
    assert log[-1][1] == Autonomy.SAFE_HOLD, log
    dry_ms = log[-1][0] - log[1][0]
    assert VALVE_SETTLE_MS + GUARD.dry_ms <= dry_ms <= VALVE_SETTLE_MS + GUARD.dry_ms + 100
    t = rig.telemetry[-1]
    assert (t.pump_pwm, t.drain_valve_open) == (0, False)


@pytest.mark.parametrize("ms", [1, 12, 100, 1000, PULSE_MS_MAX])
def test_valve_pulse_of_n_ms_is_n_ms_of_valve_pin_activity(lockstep, ms):
    rig = lockstep
    rig.board.set_adc0_voltage(volts_for_counts(300))
    before = rig.step(10)
    assert rig.send(ValvePulse(1, +1, ms)) == Ack(1, "O")
    rig.run(ms + 20, chunk_ms=ms / 4 + 1, on_step=lambda r: r.send(Heartbeat(2)))
    after = rig.pins
    fill_ms = (after.fill_high_us - before.fill_high_us) / 1000.0
    # the 1 kHz tick times both edges: N ms to within the interrupt latency (a few us)
    print(f"valve pulse {ms} ms: fill pin high {fill_ms:.4f} ms")
    assert fill_ms == pytest.approx(ms, abs=0.02)
    assert after.drain_high_us == before.drain_high_us and after.pump_high_us == 0.0
    assert not after.fill_open


@pytest.mark.parametrize("ms", [5, 40, 300])
def test_pump_pulse_runs_the_pump_n_ms_between_valve_settles(lockstep, ms):
    rig = lockstep
    rig.board.set_adc0_voltage(volts_for_counts(300))
    before = rig.step(10)
    ack = rig.send(PumpPulse(1, -1, 12000, ms))
    assert ack == Ack(1, "U", (board.pump_pwm_for_mv(12000),))
    rig.run(ms + 2 * VALVE_SETTLE_MS + 30, chunk_ms=10)
    after = rig.pins
    drain_ms = (after.drain_high_us - before.drain_high_us) / 1000.0
    duty = board.pump_duty_for_pwm(ack.values[0])
    pump_ms = (after.pump_high_us - before.pump_high_us) / 1000.0 / duty
    print(f"pump pulse {ms} ms: drain valve {drain_ms:.3f} ms, pump {pump_ms:.3f} ms "
          "(PWM high time / duty)")
    assert drain_ms == pytest.approx(ms + 2 * VALVE_SETTLE_MS, abs=0.02)
    # the pin toggles at ~977 Hz: high time / duty resolves the run to one PWM period
    assert pump_ms == pytest.approx(ms, abs=1.1)
    assert after.fill_high_us == before.fill_high_us and not after.drain_open


def test_idle_pump_and_valve_commands_do_not_cancel_a_pulse_others_do(lockstep):
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 20))
    before = rig.step(10)
    rig.send(ValvePulse(2, +1, 200))
    rig.step(30)
    assert rig.send(SetPump(3, 0, 0)) == Ack(3, "P", (0,))          # idle: pulse goes on
    assert rig.send(SetValves(4, False, False)) == Ack(4, "V")
    rig.step(40)
    assert rig.pins.fill_open and rig.telemetry[-1].pulse == PulseState.VALVE
    rig.step(200)
    pulse_ms = (rig.pins.fill_high_us - before.fill_high_us) / 1000.0
    assert pulse_ms == pytest.approx(200, abs=0.02)
    # a non-idle command cancels: pump off first, valves closed, then it applies
    mark = rig.step(5)
    rig.send(PumpPulse(5, +1, 12000, 1000))
    rig.step(100)
    assert rig.pins.pump_duty > 0 and rig.telemetry[-1].pulse == PulseState.PUMP
    rig.send(SetValves(6, False, True))
    rig.step(20)
    t = rig.telemetry[-1]
    assert (t.pulse, t.pump_pwm, t.fill_valve_open, t.drain_valve_open) == (
        PulseState.NONE, 0, False, True)
    assert not rig.pins.fill_open and rig.pins.drain_open and rig.pins.pump_duty == 0.0
    assert (rig.pins.fill_high_us - mark.fill_high_us) / 1000.0 < 130


def test_net_flow_pulses_are_signed_by_the_open_path(lockstep):
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 20))
    rig.board.set_flow_rate_hz(100.0)

    def deltas():                                     # (total, net) over 500 ms
        rig.step(50)                                  # a frame after the change first
        a = rig.telemetry[-1]
        rig.step(500)
        b = rig.telemetry[-1]
        return b.flow_pulses - a.flow_pulses, b.net_flow_pulses - a.net_flow_pulses

    total, net = deltas()                             # both closed: counted, not signed
    assert total >= 45 and net == 0
    rig.send(SetValves(2, True, False))
    total, net = deltas()
    assert net == total >= 45
    rig.send(SetValves(3, False, True))
    total, net = deltas()
    assert net == -total <= -45
    rig.send(SetPump(4, +1, 12000))                   # the pump's direction wins
    total, net = deltas()
    assert net == total >= 45


@pytest.mark.parametrize("depth_m", [0.0, 30.0, RATED_M])
def test_resting_at_the_surface_or_holding_at_depth_triggers_nothing(lockstep, depth_m):
    """Noisy A0 (the profile's transducer noise at every conversion), a live host: no
    autonomy, no guard level, no refusal in 20 s (hold at the rated depth included)."""
    rig = lockstep
    rig.send(SetTelemetryPeriod(1, 100))
    rig.board.set_adc0_noise(NOISE_V)
    rig.board.set_adc0_voltage(volts_at_depth(depth_m))
    seq = iter(range(10, 10000))
    rig.run(20000, chunk_ms=250, on_step=lambda r: r.send(SetValves(next(seq), False, False)))
    assert {(t.autonomy, t.guard) for t in rig.telemetry} == {(Autonomy.HOST, GuardLevel.OK)}
    assert rig.telemetry[-1].rejected_commands == 0
    if depth_m < RATED_M + 0.1:                       # fills allowed up to the rated depth
        assert isinstance(rig.send(SetValves(1, True, False)), Ack)


def test_per_conversion_noise_dithers_the_oversampled_reading(lockstep):
    """With the transducer noise added at every conversion, 64 raw samples spread over
    several counts and their mean resolves a voltage between two counts (as on hardware);
    without it every sample is the same count."""
    rig = lockstep
    volts = volts_for_counts(300) + 0.5 * board.ADC_REFERENCE_MV / SIMAVR_COUNTS_MAX / 2000
    rig.board.set_adc0_voltage(volts)
    _, total, lo, hi = rig.send(SampleRequest(1, 64)).values
    assert lo == hi
    rig.board.set_adc0_noise(NOISE_V)
    means = []
    for i in range(8):
        count, total, lo, hi = rig.send(SampleRequest(2 + i, 64)).values
        means.append(total / count)
    assert hi - lo >= 2
    ideal = volts * SIMAVR_COUNTS_MAX / (board.ADC_REFERENCE_MV / 1000.0) - 0.5  # floor bias
    mean = sum(means) / len(means)
    # 512 samples of sigma ~0.4 count: the mean within 0.1 count of the dithered value
    assert mean == pytest.approx(ideal, abs=0.1)
    assert rig.pins.adc_conversions >= 64 * 9
