"""DriverCore (no ROS): lockstep stamping, stale-command failsafe, rejection counting."""
from __future__ import annotations

import pytest
from vbs_drivers.allocator import REJECTED, BallastRequest, Mode
from vbs_drivers.driver_core import NS_PER_S, DriverCore
from vbs_drivers.nodes.driver_params import CHECKS, PARAMETERS
from vbs_drivers.telemetry import RawTelemetry
from vbs_sim.calibration import Calibration
from vbs_sim.parameters import ParameterError, validate
from vbs_sim.profile import load_profile

PROFILE = load_profile("standalone_vbs")
ADC_10M = (0.5 + 0.4 * 1025 * 9.81 * 10.0 / 0.4e6) * 1023 / 5.0   # 10 m (eq. 9-11 inverse)


def make_core(**overrides) -> DriverCore:
    """On synthetic frames that move no water: the drain path's proof off (its own tests:
    tests/test_pump_proof.py)."""
    params = validate(PARAMETERS, {"pump_proof.enabled": False, **overrides}, CHECKS)
    return DriverCore(PROFILE, params, Calibration())


def frame(t_s: float, seq: int = 0, pulses: int = 0) -> RawTelemetry:
    return RawTelemetry(stamp_s=t_s, seq=seq, uno_time_ms=int(t_s * 1e3), pressure_adc=ADC_10M,
                        pressure_adc_samples=1, flow_pulses=pulses, pump_pwm=0,
                        pump_direction=0, fill_valve_open=False, drain_valve_open=False,
                        failsafe_active=False, rejected_commands=0)


def ns(t_s: float) -> int:
    return int(round(t_s * NS_PER_S))


def test_default_parameters_are_valid_and_complete():
    params = validate(PARAMETERS, {}, CHECKS)
    assert params["backend"] == "sim" and params["command_timeout_s"] == 1.0


@pytest.mark.parametrize("name, value", [
    ("backend", "usb"), ("command_timeout_s", 0.0), ("serial.watchdog_ms", 50),
    ("failsafe_action", "panic"), ("calibration.pump_curve_voltages_v", []),
])
def test_invalid_parameter_is_refused_naming_it(name, value):
    with pytest.raises(ParameterError, match=name.replace(".", r"\.")):
        validate(PARAMETERS, {name: value}, CHECKS)


def test_before_any_ballast_command_the_driver_holds_and_answers_every_frame():
    core = make_core()
    for i in range(3):
        out = core.on_telemetry(frame(0.1 * i, i))
        assert out.command is not None and out.command.stamp_ns == ns(0.1 * i)
        assert out.command.command.pump_direction == 0
        assert not out.command.command.fill_valve_open
        assert not out.command.command.drain_valve_open
    assert not core.failsafe_active


def test_ballast_command_is_answered_with_its_own_stamp():
    core = make_core(**{"limits.valve_settle_s": 0.0})
    core.on_telemetry(frame(0.0))
    sc = core.on_ballast(BallastRequest(Mode.RATE, 0.07), ns(0.0))
    assert sc.stamp_ns == ns(0.0)
    assert sc.command.pump_direction == 1 and sc.command.fill_valve_open


def test_fresh_controller_gets_no_extra_commands_stamped_ahead_of_it():
    core = make_core()
    core.on_telemetry(frame(0.0))
    core.on_ballast(BallastRequest(Mode.RATE, 0.07), ns(0.0))   # valve opens (settling)
    out = core.on_telemetry(frame(0.1, 1))                        # settle done: pump starts
    assert out.command is not None
    assert out.command.command.pump_direction == 1
    assert out.command.stamp_ns == ns(0.0)     # the last ballast stamp: lockstep not released
    out = core.on_telemetry(frame(0.2, 2))     # nothing changed: nothing published
    assert out.command is None


def test_stale_ballast_commands_trigger_the_drain_failsafe_on_every_frame():
    core = make_core(command_timeout_s=0.5, failsafe_action="drain",
                     **{"limits.valve_settle_s": 0.0})
    core.on_telemetry(frame(0.0))
    core.on_ballast(BallastRequest(Mode.RATE, 0.07), ns(0.0))
    assert core.on_telemetry(frame(0.5, 1)).command is None       # exactly at the timeout
    stamps = []
    for i, t in enumerate((0.6, 0.7, 0.8)):
        out = core.on_telemetry(frame(t, 2 + i))
        assert out.command is not None
        assert out.command.command.pump_direction == -1            # drain: the vehicle rises
        assert out.command.command.drain_valve_open and not out.command.command.fill_valve_open
        stamps.append(out.command.stamp_ns)
    assert stamps == [ns(0.6), ns(0.7), ns(0.8)]                   # telemetry stamps
    assert core.failsafe_active and core.failsafe_count == 1
    # a fresh command ends the failsafe
    core.on_ballast(BallastRequest(Mode.IDLE), ns(0.8))
    assert not core.failsafe_active


def test_hold_failsafe_turns_the_pump_off_and_closes_the_valves():
    core = make_core(command_timeout_s=0.5, failsafe_action="hold",
                     **{"limits.valve_settle_s": 0.0})
    core.on_telemetry(frame(0.0))
    core.on_ballast(BallastRequest(Mode.RATE, 0.07), ns(0.0))
    out = core.on_telemetry(frame(0.7, 1))
    cmd = out.command.command
    assert (cmd.pump_direction, cmd.fill_valve_open, cmd.drain_valve_open) == (0, False, False)


def test_rejected_commands_are_counted_and_do_not_refresh_the_timeout():
    core = make_core(command_timeout_s=0.5, **{"limits.valve_settle_s": 0.0})
    core.on_telemetry(frame(0.0))
    core.on_ballast(BallastRequest(Mode.RATE, 0.07), ns(0.0))
    sc = core.on_ballast(BallastRequest(Mode.RATE, float("nan")), ns(0.4))
    assert sc.limited_by == REJECTED and sc.stamp_ns == ns(0.4)   # still answered
    assert core.allocator.status.rejected_count == 1
    out = core.on_telemetry(frame(0.6, 1))       # 0.6 s after the last VALID command
    assert core.failsafe_active and out.command is not None
    diags = {d.name: d for d in core.diagnostics(_health())}
    assert diags["vbs_driver: commands"].values["rejected"] == "1"
    assert diags["vbs_driver: commands"].values["failsafe_active"] == "True"


def _health():
    from vbs_drivers.backends.base import LinkHealth
    return LinkHealth(backend="sim", connected=True, state="streaming", frames=1)


def test_wall_time_stamps_are_copied_to_the_nanosecond():
    """A float of ~1.8e9 s cannot hold nanoseconds: the exact stamp must pass through."""
    import dataclasses

    core = make_core()
    stamp_ns = 1_797_186_140_029_765_103
    f = dataclasses.replace(frame(stamp_ns * 1e-9), stamp_ns=stamp_ns)
    out = core.on_telemetry(f)
    assert out.stamp_ns == stamp_ns and out.command.stamp_ns == stamp_ns
