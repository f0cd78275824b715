"""The driver's safety logic without ROS (issue 10): each named failsafe fires for its cause
and not on a vehicle resting at the surface or holding at depth; latching and the operator's
clear; the ascend action overrides the controller; command authority; the no-return
interlock; recovery after a respawn (water from the Uno's signed count, its autonomous drain
carried on)."""
from __future__ import annotations

import dataclasses
import math

import pytest
from vbs_drivers.allocator import BallastRequest, Mode
from vbs_drivers.backends.base import LinkHealth
from vbs_drivers.calibration_procedures import KIND_PUMP_CURVE
from vbs_drivers.driver_core import FAILSAFE, NS_PER_S, UNO_DRAIN, DriverCore
from vbs_drivers.failsafes import (
    DEPTH_FROZEN,
    DEPTH_JUMP,
    DEPTH_OUT_OF_RANGE,
    DEPTH_STALE,
    EMERGENCY_FROM_OTHER,
    PUMP_NO_FLOW,
    STALE_COMMANDS,
)
from vbs_drivers.interlocks import NO_RETURN
from vbs_drivers.nodes.driver_params import CHECKS, PARAMETERS
from vbs_drivers.telemetry import RawTelemetry
from vbs_sim.calibration import Calibration, CalibrationError
from vbs_sim.parameters import validate
from vbs_sim.profile import load_profile
from vbs_uno.board import pump_pwm_for_voltage

PROFILE = load_profile("standalone_vbs")
RHO_G = 1025.0 * 9.81
PULSE_KG = 1.0e-3 / 450.0 * 1025.0
PWM_12V = pump_pwm_for_voltage(12.0, 14.8)
OWNER = "/vbs/depth_controller"


def adc_at(depth_m: float) -> float:
    """Mean reading of a depth under the default (bin-centre) conversion."""
    return (0.5 + RHO_G * depth_m / 0.4e6) * 1024 / 5.0 - 0.5


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def make_core(clock=None, **overrides) -> DriverCore:
    """The core on synthetic frames (no water moves unless a test says so): the drain path's
    proof is off unless asked for (its own tests: tests/test_pump_proof.py)."""
    params = validate(PARAMETERS, {"initial_water_mass_kg": 2.5,
                                   "limits.valve_settle_s": 0.0,
                                   "pump_proof.enabled": False, **overrides}, CHECKS)
    return DriverCore(PROFILE, params, Calibration(), wall_clock=clock or Clock())


def frame(t_s: float, depth_m: float = 30.0, *, adc: float | None = None, seq: int = 0,
          pulses: int = 0, net: int = 0, direction: int = 0, fill=False, drain=False,
          pwm: int = 0, samples: int = 16, autonomy: int = 0, jitter: bool = True
          ) -> RawTelemetry:
    """A frame; ``jitter``: the tiny per-frame change of a dithered 16x mean at rest."""
    if adc is None:
        adc = adc_at(depth_m) + (0.0625 * (seq % 3) if jitter else 0.0)
    return RawTelemetry(stamp_s=t_s, seq=seq, uno_time_ms=int(t_s * 1e3), pressure_adc=adc,
                        pressure_adc_samples=samples, flow_pulses=pulses, pump_pwm=pwm,
                        pump_direction=direction, fill_valve_open=fill,
                        drain_valve_open=drain, failsafe_active=autonomy != 0,
                        rejected_commands=0, autonomy_state=autonomy, net_flow_pulses=net)


def ns(t_s: float) -> int:
    return int(round(t_s * NS_PER_S))


def command(core: DriverCore, t_s: float, request=None, source: str = OWNER,
            publishers=(OWNER,)):
    return core.on_ballast(request or BallastRequest(Mode.IDLE), ns(t_s), source,
                           list(publishers))


def run(core: DriverCore, seconds: float, t0: float = 0.0, dt: float = 0.1, clock=None,
        commanding: bool = True, **frame_kw):
    """Frames every dt (and an IDLE command after each, as a live controller) ->
    the last output."""
    out = None
    n = int(round(seconds / dt))
    for i in range(n):
        t = t0 + i * dt
        if clock is not None:
            clock.t += dt
        kw = {k: (v(i, t) if callable(v) else v) for k, v in frame_kw.items()}
        out = core.on_telemetry(frame(t, seq=i, **kw))
        if commanding:
            command(core, t)
    return out


# -- no false alarms -----------------------------------------------------------------------
def test_no_failsafe_at_rest_at_the_surface_or_holding_at_depth():
    for depth in (0.0, 30.0, 60.0):
        # dithered 16x readings, pump off, valves closed, a live controller: 5 minutes
        core = make_core()
        out = run(core, 300.0, depth_m=depth)
        assert not core.failsafe_active, (depth, core.failsafe_reason)
        assert out.command is None or out.command.limited_by != FAILSAFE
        # an undithered reading that never changes (a quiet sensor at rest): still nothing,
        # "frozen" is judged against water the pump or valves move, not against time
        core = make_core()
        run(core, 300.0, depth_m=depth, jitter=False)
        assert not core.failsafe_active, (depth, core.failsafe_reason)
    # holding at depth with gram pulses both ways (net zero) on a bit-identical reading
    core = make_core()
    run(core, 120.0, depth_m=30.0, jitter=False, fill=lambda i, t: i % 20 == 0,
        net=lambda i, t: 2 * ((i + 19) // 20) - 2 * ((i + 9) // 20),
        pulses=lambda i, t: 2 * ((i + 19) // 20) + 2 * ((i + 9) // 20),
        drain=lambda i, t: i % 20 == 10)
    assert not core.failsafe_active, core.failsafe_reason
    # resting at the surface with the pump draining a pinned hull (no depth change at all)
    core = make_core()
    run(core, 60.0, depth_m=0.1, jitter=False, direction=-1, drain=True, pwm=PWM_12V,
        pulses=lambda i, t: 3 * i, net=lambda i, t: -3 * i)
    assert DEPTH_FROZEN not in core.monitor.latched


# -- each failsafe fires for its cause ----------------------------------------------------------
def test_depth_stale_fires_on_the_wall_clock_and_drains_without_telemetry():
    clock = Clock()
    core = make_core(clock)
    run(core, 2.0, clock=clock)
    command(core, 2.0, BallastRequest(Mode.RATE, 0.05))
    assert core.on_wall_tick() is None                    # frames are recent
    clock.t += 2.5                                        # telemetry stops
    sc = core.on_wall_tick()
    assert DEPTH_STALE in core.monitor.latched and sc is not None
    assert sc.limited_by == FAILSAFE or sc.command.pump_direction == -1
    assert sc.command.drain_valve_open and not sc.command.fill_valve_open
    clock.t += 0.1
    assert core.on_wall_tick().command.pump_direction == -1          # ascend: drain pump on
    assert "depth_stale" in core.failsafe_reason


def test_depth_out_of_range_one_bad_frame_is_dropped_a_persisting_one_fires():
    core = make_core()
    out = core.on_telemetry(frame(0.0, adc=0.0))             # the 0-count first frame
    assert not out.pressure_valid and not core.failsafe_active
    assert out.command is not None and out.command.stamp_ns == 0   # still answered
    run(core, 2.0, t0=0.1)
    assert not core.failsafe_active
    for i in range(6):                                          # a broken wire: 0 counts
        core.on_telemetry(frame(2.1 + 0.1 * i, adc=0.0, seq=100 + i))
    assert DEPTH_OUT_OF_RANGE in core.monitor.latched
    core = make_core()
    run(core, 1.0)
    for i in range(6):                                          # deeper than the sensor
        out = core.on_telemetry(frame(1.0 + 0.1 * i, depth_m=160.0, seq=10 + i))
    assert DEPTH_OUT_OF_RANGE in core.monitor.latched and not out.pressure_valid


def test_depth_frozen_fires_when_water_moves_and_the_reading_does_not():
    core = make_core()
    run(core, 1.0, depth_m=30.0)
    command(core, 1.0, BallastRequest(Mode.RATE, 0.1))
    # the fill runs: 0.1 kg/s of flow pulses, the reading stays bit-identical
    rate_pulses = 0.1 / PULSE_KG * 0.1
    out = run(core, 6.0, t0=1.0, depth_m=30.0, jitter=False, direction=1, fill=True,
              pwm=PWM_12V, pulses=lambda i, t: int(i * rate_pulses),
              net=lambda i, t: int(i * rate_pulses), commanding=False)
    assert DEPTH_FROZEN in core.monitor.latched, core.monitor.latched
    assert out.command.command.pump_direction == -1 and out.command.limited_by == FAILSAFE


def test_depth_jump_fires_when_repeated_not_for_one_step_or_a_fast_descent():
    core = make_core()
    out = run(core, 10.0, depth_m=lambda i, t: 30.0 + (8.0 if i % 2 else 0.0))
    assert DEPTH_JUMP in core.monitor.latched
    core = make_core()
    run(core, 10.0, depth_m=lambda i, t: 30.0 + (3.0 if t >= 5.0 else 0.0))   # one step
    assert not core.failsafe_active, core.failsafe_reason
    core = make_core()
    run(core, 60.0, depth_m=lambda i, t: 0.8 * t)               # terminal velocity at +2.5 kg
    assert not core.failsafe_active, core.failsafe_reason
    assert out is not None


def test_pump_no_flow_fires_when_the_pump_runs_dry_and_not_against_its_head():
    core = make_core()
    run(core, 1.0)
    command(core, 1.0, BallastRequest(Mode.RATE, -0.05))
    run(core, 4.0, t0=1.0, direction=-1, drain=True, pwm=PWM_12V, commanding=False)
    assert PUMP_NO_FLOW in core.monitor.latched
    core = make_core()                       # flowing: no alarm
    run(core, 10.0, direction=-1, drain=True, pwm=PWM_12V, pulses=lambda i, t: 4 * i,
        net=lambda i, t: -4 * i)
    assert not core.failsafe_active
    core = make_core()                       # against a head beyond the pump's 6.8 bar
    run(core, 10.0, depth_m=85.0, direction=-1, drain=True, pwm=PWM_12V)
    assert PUMP_NO_FLOW not in core.monitor.latched


# -- latching, clearing, the action ------------------------------------------------------------
def test_a_sensor_failsafe_latches_until_gone_and_cleared_and_overrides_the_controller():
    core = make_core()
    run(core, 10.0, depth_m=lambda i, t: 30.0 + (8.0 if i % 2 else 0.0))
    assert DEPTH_JUMP in core.monitor.latched
    sc = command(core, 10.0, BallastRequest(Mode.RATE, 0.1))      # the controller fills
    assert sc.command.pump_direction == -1 and sc.limited_by == FAILSAFE
    ok, msg = core.clear_failsafe()                                 # jumps still in window
    assert not ok and "depth_jump" in msg
    run(core, 12.0, t0=10.0)                                        # steady again
    assert DEPTH_JUMP in core.monitor.latched                       # latched: still ascending
    ok, msg = core.clear_failsafe()
    assert ok and "depth_jump" in msg and not core.failsafe_active
    sc = command(core, 22.0, BallastRequest(Mode.RATE, 0.1))
    assert sc.command.pump_direction == 1 or sc.command.fill_valve_open   # obeyed again


def test_stale_commands_release_the_owner_and_clear_by_themselves():
    core = make_core(command_timeout_s=0.5)
    run(core, 1.0)
    assert core.authority.owner == OWNER
    out = run(core, 1.0, t0=1.0, commanding=False)
    assert core.stale_active and STALE_COMMANDS in core.failsafe_reason
    assert out.command.command.pump_direction == -1               # failsafe_action drain
    assert core.authority.owner == ""                              # released
    new = "/vbs/depth_controller_respawned"
    sc = command(core, 2.0, BallastRequest(Mode.IDLE), new, [new])
    assert sc is not None and core.authority.owner == new and not core.failsafe_active


# -- command authority -------------------------------------------------------------------------
def test_one_source_is_obeyed_a_second_publisher_is_refused_and_reported():
    core = make_core()
    core.on_telemetry(frame(0.0))
    both = [OWNER, "/intruder"]
    assert command(core, 0.0, publishers=both) is not None
    sc = command(core, 0.1, BallastRequest(Mode.RATE, 0.1), "/intruder", both)
    assert sc is None and core.refused_commands == 1
    assert command(core, 0.2, BallastRequest(Mode.RATE, 0.1), "/spoof", both) is None
    diags = {d.name: d for d in core.diagnostics(_health())}
    auth = diags["vbs_driver: authority"]
    assert auth.level == 1 and "/intruder" in auth.message
    assert auth.values["owner"] == OWNER
    # a command without a source is the topic's only publisher, else ambiguous
    core = make_core()
    core.on_telemetry(frame(0.0))
    assert core.on_ballast(BallastRequest(Mode.IDLE), 0, "", [OWNER]) is not None
    assert core.authority.owner == OWNER
    assert core.on_ballast(BallastRequest(Mode.IDLE), 0, "", both) is None


def test_emergency_surface_from_anyone_is_obeyed_and_holds_against_the_owner():
    core = make_core()
    core.on_telemetry(frame(0.0))
    both = [OWNER, "/operator"]
    command(core, 0.0, BallastRequest(Mode.RATE, 0.1), publishers=both)
    sc = command(core, 0.1, BallastRequest(Mode.EMERGENCY_SURFACE), "/operator", both)
    assert sc.command.pump_direction == -1 and sc.command.drain_valve_open
    assert EMERGENCY_FROM_OTHER in core.monitor.latched
    sc = command(core, 0.2, BallastRequest(Mode.RATE, 0.1), publishers=both)
    assert sc.command.pump_direction == -1                      # the owner cannot undo it
    ok, _ = core.clear_failsafe()
    assert ok
    sc = command(core, 0.3, BallastRequest(Mode.RATE, 0.1), publishers=both)
    assert sc.command.pump_direction == 1


# -- no-return interlock -----------------------------------------------------------------------
def test_fills_that_would_put_the_vehicle_past_recovery_are_refused():
    heavy = 2.5 + 0.8                       # +0.8 kg at 50 m: a drain could not stop above 61 m
    core = make_core(initial_water_mass_kg=heavy)
    out = run(core, 1.0, depth_m=50.0)
    sc = command(core, 1.0, BallastRequest(Mode.RATE, 0.05))
    assert sc.limited_by == NO_RETURN and sc.command.pump_direction == 0
    assert not sc.command.fill_valve_open
    a = out.actuators
    assert math.isfinite(a.no_return_margin_m) and a.no_return_margin_m < 10.0
    sc = command(core, 1.1, BallastRequest(Mode.RATE, -0.05))          # draining is fine
    assert sc.command.pump_direction == -1
    diags = {d.name: d for d in core.diagnostics(_health())}
    assert diags["vbs_driver: no_return"].level == 1
    # shallow, the same fill is allowed; light, the margin is infinite
    core = make_core(initial_water_mass_kg=2.4)
    out = run(core, 1.0, depth_m=10.0)
    assert command(core, 1.0, BallastRequest(Mode.RATE, 0.05)).command.fill_valve_open
    assert out.actuators.no_return_margin_m == math.inf


# -- recovery after a respawn ------------------------------------------------------------------
def test_a_respawned_driver_takes_the_water_from_the_unos_signed_count():
    core = make_core()
    out = core.on_telemetry(frame(500.0, pulses=2000, net=-450))     # the Uno moved -1 L
    assert out.tank.water_mass_kg == pytest.approx(2.5 - 450 * PULSE_KG, rel=1e-9)
    assert core.converter.flow.recovered_kg == pytest.approx(-450 * PULSE_KG)
    out = core.on_telemetry(frame(500.1, seq=1, pulses=2010, net=-440, fill=True))
    assert out.tank.water_mass_kg == pytest.approx(2.5 - 440 * PULSE_KG, rel=1e-9)
    core = make_core(initial_water_at="driver_start")
    out = core.on_telemetry(frame(500.0, pulses=2000, net=-450))
    assert out.tank.water_mass_kg == pytest.approx(2.5)


def test_a_respawned_driver_carries_on_the_unos_own_drain_until_a_command_comes():
    core = make_core()
    out = core.on_telemetry(frame(500.0, autonomy=1, direction=-1, drain=True, pwm=250))
    assert out.command.limited_by == UNO_DRAIN and out.command.command.drain_valve_open
    out = core.on_telemetry(frame(500.1, seq=1))          # the Uno handed back (HOST)
    assert out.command.command.pump_direction == -1       # the drain goes on
    assert out.actuators.uno_autonomy_state == 0
    sc = command(core, 500.2, BallastRequest(Mode.IDLE))
    assert sc.command.pump_direction == 0 and not sc.command.drain_valve_open
    # SAFE_HOLD (the Uno surfaced and holds): hold, do not drain
    core = make_core()
    out = core.on_telemetry(frame(500.0, autonomy=3))
    assert out.command.command.pump_direction == 0 and not out.command.command.drain_valve_open


def test_not_armed_holds_and_answers_every_frame():
    core = make_core()
    core.disarm()
    for i in range(3):
        out = core.on_telemetry(frame(0.1 * i, seq=i))
        assert out.command.stamp_ns == ns(0.1 * i) and out.command.command.pump_direction == 0
    sc = command(core, 0.3, BallastRequest(Mode.RATE, 0.1))
    assert sc.command.pump_direction == 0 and not sc.command.fill_valve_open
    core.arm()
    assert core.on_telemetry(frame(0.4, seq=4)).command.command.fill_valve_open


def _health():
    return LinkHealth(backend="sim", connected=True, state="streaming", frames=1)


def test_every_diagnostic_status_is_reported():
    core = make_core()
    run(core, 1.0)
    names = [d.name for d in core.diagnostics(_health())]
    assert names == ["vbs_driver: link", "vbs_driver: lifecycle", "vbs_driver: commands",
                     "vbs_driver: authority", "vbs_driver: failsafes",
                     "vbs_driver: interlocks", "vbs_driver: no_return", "vbs_driver: pump_proof",
                     "vbs_driver: drop_weight",
                     "vbs_driver: calibration", "vbs_driver: estimates"]
    assert dataclasses.is_dataclass(core.diagnostics(_health())[0])


def test_no_calibration_before_activate():
    core = make_core()
    core.disarm()
    with pytest.raises(CalibrationError, match="not active"):
        core.start_calibration(KIND_PUMP_CURVE, 0.0, 1.0)
