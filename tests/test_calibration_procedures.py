"""Calibration procedures run by the driver core against the vbs_sim Plant (sim backend path):
the plant's true sensor constants differ from the driver's profile, and calibration must
recover them; results go to the calibration file and are loaded back."""
from __future__ import annotations

import pytest
from vbs_drivers.calibration_procedures import (
    KIND_FLOW_PULSES,
    KIND_PRESSURE_ZERO,
    KIND_PUMP_CURVE,
)
from vbs_drivers.driver_core import DriverCore
from vbs_drivers.nodes.driver_params import CHECKS, PARAMETERS
from vbs_drivers.telemetry import RawTelemetry
from vbs_sim.calibration import (
    Calibration,
    CalibrationError,
    load_calibration,
    save_calibration,
)
from vbs_sim.parameters import validate
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile
from vbs_sim.pump import Pump

DRIVER_PROFILE = load_profile("standalone_vbs")          # V_offset 0.5 V, 450 pulses/L
TRUE_OFFSET_V, TRUE_PPL = 0.55, 500.0
DT = 0.05                                                # [s] telemetry period
RHO = 1025.0


def true_plant(depth_m: float, mass_kg: float, seed: int = 7) -> Plant:
    prof = load_profile("standalone_vbs", overrides={
        "sensor.transducer.offset_v": TRUE_OFFSET_V, "sensor.flow.pulses_per_litre": TRUE_PPL})
    return Plant(prof, initial_depth_m=depth_m, initial_water_mass_kg=mass_kg, seed=seed)


def make_core(mass_kg: float, **overrides) -> DriverCore:
    params = validate(PARAMETERS, {"initial_water_mass_kg": mass_kg, **overrides}, CHECKS)
    return DriverCore(DRIVER_PROFILE, params, Calibration())


def run(core: DriverCore, plant: Plant, max_s: float) -> None:
    """Telemetry from the plant -> core; the core's commands -> plant (what the node does)."""
    cmd = None
    seq = 0
    while plant.state.t_s < max_s:
        s = plant.state
        f = RawTelemetry(stamp_s=s.t_s, seq=seq, uno_time_ms=int(s.t_s * 1e3),
                         pressure_adc=plant.sensor_adc_counts(), pressure_adc_samples=1,
                         flow_pulses=s.flow_pulses,
                         pump_pwm=0, pump_direction=cmd.pump_direction if cmd else 0,
                         fill_valve_open=cmd.fill_valve_open if cmd else False,
                         drain_valve_open=cmd.drain_valve_open if cmd else False,
                         failsafe_active=False, rejected_commands=0)
        out = core.on_telemetry(f)
        if out.command is not None:
            cmd = out.command.command
        if core.procedure is not None and core.procedure.done:
            return
        plant.step(DT, cmd) if cmd is not None else plant.step(DT)
        seq += 1
    raise AssertionError(f"calibration did not finish in {max_s} s")


def test_pressure_zero_recovers_the_true_offset_voltage(tmp_path):
    plant = true_plant(depth_m=0.0, mass_kg=2.0)   # light: floats at the surface
    core = make_core(2.0)
    core.start_calibration(KIND_PRESSURE_ZERO, 0.0, 2.0)
    run(core, plant, 10.0)
    result = core.finish_calibration(str(tmp_path / "cal.yaml"))
    assert result.success, result.message
    # half a count (2.44 mV) of bias is possible with weak dither, plus eq. 9's 1023/1024
    # scale on 0.55 V (0.5 mV)
    assert result.values[0] == pytest.approx(TRUE_OFFSET_V, abs=0.0025 + 0.0006)
    assert core.converter.model.offset_v == result.values[0]     # in use from now on
    loaded = load_calibration(tmp_path / "cal.yaml")
    assert loaded.loaded and loaded.pressure_offset_v == pytest.approx(result.values[0])


def _fill_run_volume_l(duration_s: float) -> float:
    """The "known volume": what the same run moves, measured independently (plant truth)."""
    plant, core = true_plant(10.0, 2.0), make_core(2.0)
    m0 = plant.state.water_mass_kg
    core.start_calibration(KIND_FLOW_PULSES, 1.0, duration_s)   # volume unused for truth
    run(core, plant, duration_s + 5.0)
    return (plant.state.water_mass_kg - m0) / plant.state.water_density_kgpm3 * 1e3


def test_flow_pulses_per_litre_from_a_known_volume(tmp_path):
    duration = 10.0
    volume_l = _fill_run_volume_l(duration)
    assert 0.5 < volume_l < 1.0          # ~0.7 L at 12 V for 10 s (4.5 L/min)
    plant, core = true_plant(10.0, 2.0), make_core(2.0)
    core.start_calibration(KIND_FLOW_PULSES, volume_l, duration)
    run(core, plant, duration + 5.0)
    result = core.finish_calibration(str(tmp_path / "cal.yaml"))
    assert result.success, result.message
    # ~350 pulses counted: +-1 pulse of the sensor's sub-pulse remainder = 0.3 %
    assert result.values[0] == pytest.approx(TRUE_PPL, rel=0.005)
    assert load_calibration(tmp_path / "cal.yaml").pulses_per_litre == pytest.approx(
        result.values[0])


def test_pump_curve_matches_the_pump_model_fig6a(tmp_path):
    # on the surface with a light tank (as on a bench): the pump works against the tank's
    # air cushion only (0.16-0.5 bar, Boyle), no passive inflow (at depth the open fill
    # path's passive flow would exceed the pump's and hide its curve)
    plant, core = true_plant(0.0, 1.0), make_core(1.0)
    core.calibration.pulses_per_litre = TRUE_PPL       # as if K and V_offset were calibrated
    core.calibration.pressure_offset_v = TRUE_OFFSET_V
    core._build_converter(keep_mass=True)
    core.start_calibration(KIND_PUMP_CURVE, 0.0, 3.0)  # 3 s per step, 1 s settle (default)
    run(core, plant, 6 * 3.0 + 5.0)
    result = core.finish_calibration(str(tmp_path / "cal.yaml"))
    assert result.success, result.message
    volts, flows = result.values[0::2], result.values[1::2]
    assert volts == [9.0, 10.0, 11.0, 12.0, 13.0, 14.0]
    heads = core.calibration.pump_curve_head_pa
    pump = Pump(DRIVER_PROFILE)
    for v, q, head in zip(volts, flows, heads, strict=True):
        assert 0.0 < head < 0.6e5
        # paper section 4.2: 4.5 L/min at 12 V, linear in V (Fig. 6a); the head lowers it
        # as the vbs_sim pump model says (the plant runs that model)
        model_kgps = pump.flow_m3ps(v, head) * RHO
        assert model_kgps <= 4.5e-3 / 60 * v / 12 * RHO
        # 2 s of counting at ~0.06-0.09 kg/s = 110-170 pulses: +-1 pulse = 0.9 %, and the
        # step's mean head stands for a head that rises during the step
        assert q == pytest.approx(model_kgps, rel=0.012), (v, q, model_kgps)
    assert all(b > a for a, b in zip(flows, flows[1:], strict=False))   # Fig. 6a: flow rises with voltage


def test_calibration_file_roundtrip_and_bad_file_named(tmp_path):
    cal = Calibration(pressure_offset_v=0.51, pressure_offset_variance_v2=1e-8,
                      pulses_per_litre=460.0, pump_curve_voltage_v=[9.0, 14.0],
                      pump_curve_flow_kgps=[0.05, 0.09], pump_curve_head_pa=[0.0, 0.0])
    path = save_calibration(cal, tmp_path / "c.yaml")
    back = load_calibration(path)
    assert (back.pressure_offset_v, back.pulses_per_litre) == (0.51, 460.0)
    assert back.pump_curve_flow_kgps == [0.05, 0.09]
    assert not load_calibration(tmp_path / "missing.yaml").loaded
    (tmp_path / "bad.yaml").write_text("version: 1\npulses_per_litre: -3\n")
    with pytest.raises(CalibrationError, match="pulses_per_litre"):
        load_calibration(tmp_path / "bad.yaml")


def test_calibration_refuses_a_second_run_and_bad_inputs():
    core = make_core(2.0)
    with pytest.raises(CalibrationError, match="known_volume_l"):
        core.start_calibration(KIND_FLOW_PULSES, 0.0, 1.0)
    core.start_calibration(KIND_PRESSURE_ZERO, 0.0, 1.0)
    with pytest.raises(CalibrationError, match="already running"):
        core.start_calibration(KIND_PRESSURE_ZERO, 0.0, 1.0)
    with pytest.raises(CalibrationError):
        make_core(2.0).start_calibration(9, 0.0, 1.0)


def test_calibrated_pump_curve_is_used_by_the_allocator(tmp_path):
    """A pump that delivers 10 % less than the model: after calibration the allocator asks
    for the voltage that gives the wanted rate on the real pump."""
    from vbs_drivers.allocator import BallastRequest, Mode, TankReading

    rate = 0.07                                            # [kg/s]
    reading = TankReading(2.5, 101325.0 + RHO * 9.81 * 10.0, 101325.0)   # head < 0
    v_model = 12.0 * (rate / RHO) / (4.5e-3 / 60)          # linear curve: 10.93 V
    cal = Calibration(pump_curve_voltage_v=[9.0, 14.0],
                      pump_curve_flow_kgps=[0.9 * 4.5e-3 / 60 * 9 / 12 * RHO,
                                            0.9 * 4.5e-3 / 60 * 14 / 12 * RHO],
                      pump_curve_head_pa=[0.0, 0.0])
    save_calibration(cal, tmp_path / "c.yaml")
    params = validate(PARAMETERS, {"initial_water_mass_kg": 2.5, "limits.valve_settle_s": 0.0},
                      CHECKS)
    core = DriverCore(DRIVER_PROFILE, params, load_calibration(tmp_path / "c.yaml"))
    cmd, _ = core.allocator.allocate(BallastRequest(Mode.RATE, rate), reading)
    assert cmd.pump_voltage_v == pytest.approx(v_model / 0.9, rel=1e-6)
    uncalibrated = make_core(2.5)
    cmd0, _ = uncalibrated.allocator.allocate(BallastRequest(Mode.RATE, rate), reading)
    assert cmd0.pump_voltage_v == pytest.approx(v_model, rel=1e-9)
