"""Raw telemetry -> engineering units (paper eq. 8-11) and tank mass from flow pulses."""
from __future__ import annotations

import dataclasses
import math

import pytest
from vbs_drivers.limits import DriverLimits
from vbs_drivers.telemetry import (
    FlowIntegrator,
    RawTelemetry,
    TelemetryConverter,
    convert_pressure,
    sensor_model,
)
from vbs_sim.calibration import Calibration
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile

PROFILE = load_profile("standalone_vbs")
LIMITS = DriverLimits.from_profile(PROFILE)
# these tests pin the paper's eq. 9 arithmetic (V = 5/1023 counts): the driver's "eq9"
# conversion; the default bin-centre conversion (issue 11) is pinned in
# tests/test_driver_depth_bias.py
MODEL = sensor_model(PROFILE, LIMITS, Calibration(), "eq9")
RHO, G = 1025.0, 9.81
PULSE_KG = 1.0e-3 / 450.0 * RHO         # profile: 450 pulses/L


def frame(t_s=0.0, seq=0, adc=102.3, samples=1, pulses=0, direction=0, fill=False,
          drain=False) -> RawTelemetry:
    return RawTelemetry(stamp_s=t_s, seq=seq, uno_time_ms=int(t_s * 1000), pressure_adc=adc,
                        pressure_adc_samples=samples, flow_pulses=pulses, pump_pwm=0,
                        pump_direction=direction, fill_valve_open=fill, drain_valve_open=drain,
                        failsafe_active=False, rejected_commands=0)


def test_2_5_volts_is_0_8_mpa_gauge_and_79_6_m():
    # eq. 9: 511.5 counts x 5/1023 = 2.5 V; eq. 10: (2.5 - 0.5) x 0.4 = 0.8 MPa;
    # eq. 11: 0.8e6 / (1025 x 9.81) = 79.56 m
    p = convert_pressure(MODEL, 511.5, 1)
    assert p.sensor_voltage_v == pytest.approx(2.5, abs=1e-12)
    assert p.gauge_pa == pytest.approx(0.8e6, rel=1e-12)
    assert p.absolute_pa == pytest.approx(0.8e6 + 101325.0, rel=1e-12)
    assert p.depth_m == pytest.approx(79.56, abs=0.005)


def test_offset_voltage_reads_zero_gauge_pressure():
    counts = 0.5 * 1023 / 5.0                     # V_offset = 0.5 V
    p = convert_pressure(MODEL, counts, 1)
    assert p.gauge_pa == pytest.approx(0.0, abs=1e-6)
    assert p.absolute_pa == pytest.approx(101325.0)


def test_pressure_variance_from_quantisation_and_noise():
    q = 5.0 / 1023                                # [V] one count (eq. 9)
    sigma_n = 0.002                               # profile transducer noise [V]
    slope = 0.4e6                                 # [Pa/V] eq. 10
    p1 = convert_pressure(MODEL, 300.0, 1)
    assert p1.variance_pa2 == pytest.approx(slope ** 2 * (q * q / 12 + sigma_n ** 2), rel=1e-12)
    # the mean of 16: the noise averages, and the quantisation error except the bias the
    # noise leaves at each level (the sawtooth's first harmonic, damped by the Gaussian:
    # (q^2 / 2 pi^2) exp(-4 pi^2 sigma^2 / q^2), 0.1 % of q^2 / 12 here)
    bias = q * q / (2 * math.pi ** 2) * math.exp(-4 * math.pi ** 2 * sigma_n ** 2 / q ** 2)
    assert bias / (q * q / 12) == pytest.approx(0.0008, abs=0.0002)
    p16 = convert_pressure(MODEL, 300.0, 16)
    assert p16.variance_pa2 == pytest.approx(
        slope ** 2 * ((q * q / 12 + sigma_n ** 2 - bias) / 16 + bias), rel=1e-6)
    assert p1.depth_variance_m2 == pytest.approx(p1.variance_pa2 / (RHO * G) ** 2, rel=1e-12)
    # one count is 0.194 m of sea water: the 1-sigma depth is a fraction of it
    assert 0.05 < math.sqrt(p1.depth_variance_m2) < 0.194
    assert 0.022 < math.sqrt(p16.depth_variance_m2) < 0.026
    # without noise an average does not beat the step; with much noise it is all noise
    quiet = dataclasses.replace(MODEL, noise_std_v=0.0)
    assert convert_pressure(quiet, 300.0, 16).variance_pa2 == pytest.approx(
        slope ** 2 * q * q / 12, rel=1e-5)          # B's series, 40 terms and its tail
    loud = dataclasses.replace(MODEL, noise_std_v=2.0 * q)
    assert convert_pressure(loud, 300.0, 16).variance_pa2 == pytest.approx(
        slope ** 2 * (q * q / 12 + 4.0 * q * q) / 16, rel=1e-6)


def _integrator(mass=2.0, var=0.0, sigma=0.05) -> FlowIntegrator:
    return FlowIntegrator(MODEL, mass, var, sigma)


def test_fill_pulses_add_water_and_variance_grows_per_pulse():
    flow = _integrator()
    sea = 101325.0 + RHO * G * 10.0
    flow.update(frame(pulses=1000), sea)                      # first frame: reference
    est = flow.update(frame(pulses=1450, direction=1, fill=True), sea)
    assert est.water_mass_kg == pytest.approx(2.0 + 1.025, rel=1e-12)   # 450 pulses = 1 L
    assert est.water_mass_variance_kg2 == pytest.approx(450 * (0.05 * PULSE_KG) ** 2)
    est = flow.update(frame(pulses=1675, direction=-1, drain=True), sea)
    assert est.water_mass_kg == pytest.approx(2.0 + 1.025 - 0.5125, rel=1e-12)
    assert est.water_mass_variance_kg2 == pytest.approx(675 * (0.05 * PULSE_KG) ** 2)


def test_unsigned_pulses_right_after_a_signed_flow_are_its_tail():
    """A protocol 2 Uno gives pulses with both paths closed no sign: within FLOW_TAIL_MS of
    the last signed ones they are that flow's (a fill valve pulse whose pulses come in the
    next frame), later they are uncertainty only."""
    flow = _integrator()
    sea = 101325.0 + RHO * G * 30.0
    flow.update(_signed(0.0, 1000, 0), sea)
    flow.update(_signed(0.1, 1003, 3, fill=True), sea)          # 3 pulses while open
    est = flow.update(_signed(0.2, 1005, 3), sea)               # 2 more just after it shut
    assert est.water_mass_kg == pytest.approx(2.0 + 5 * PULSE_KG, rel=1e-12)
    assert flow.tail_pulses == 2
    var = est.water_mass_variance_kg2
    est = flow.update(_signed(1.2, 1007, 3), sea)               # 1 s on: not the fill's
    assert est.water_mass_kg == pytest.approx(2.0 + 5 * PULSE_KG, rel=1e-12)
    assert est.water_mass_variance_kg2 == pytest.approx(var + (2 * PULSE_KG) ** 2)
    flow.update(_signed(1.3, 1010, 0, drain=True), sea)         # a drain: 3 out
    est = flow.update(_signed(1.4, 1011, 0), sea)               # its tail
    assert est.water_mass_kg == pytest.approx(2.0 + 1 * PULSE_KG, rel=1e-12)


def _signed(t_s, pulses, net, fill=False, drain=False) -> RawTelemetry:
    return RawTelemetry(stamp_s=t_s, seq=int(t_s * 10), uno_time_ms=int(round(t_s * 1000)),
                        pressure_adc=600.0, pressure_adc_samples=16, flow_pulses=pulses,
                        pump_pwm=0, pump_direction=0, fill_valve_open=fill,
                        drain_valve_open=drain, failsafe_active=False, rejected_commands=0,
                        net_flow_pulses=net)


def test_pulse_counter_wraps_at_uint32():
    flow = _integrator()
    flow.update(frame(pulses=2 ** 32 - 100), 2.0e5)
    est = flow.update(frame(pulses=350, direction=1, fill=True), 2.0e5)
    assert est.water_mass_kg == pytest.approx(2.0 + 450 * PULSE_KG, rel=1e-12)
    assert flow.counter_resets == 0


def test_board_restart_counts_the_new_pulses_only():
    flow = _integrator()
    flow.update(frame(pulses=5000), 2.0e5)
    est = flow.update(frame(pulses=90, direction=1, fill=True), 2.0e5)
    assert flow.counter_resets == 1
    assert est.water_mass_kg == pytest.approx(2.0 + 90 * PULSE_KG, rel=1e-12)


def test_passive_flow_direction_follows_the_pressure_through_an_open_path():
    sea_deep = 101325.0 + RHO * G * 20.0                      # 3 bar abs > tank air
    flow = _integrator()
    flow.update(frame(pulses=0), sea_deep)
    est = flow.update(frame(pulses=45, fill=True), sea_deep)  # pump off, fill valve open
    assert est.water_mass_kg > 2.0 and est.flow_direction == 1
    flow = _integrator(mass=4.5)                              # air ~3.7 bar abs at 4.5 kg
    flow.update(frame(pulses=0), 101325.0)
    assert flow.air_pressure_pa() > 101325.0
    est = flow.update(frame(pulses=45, drain=True), 101325.0)  # tank air > sea: out
    assert est.water_mass_kg < 4.5 and est.flow_direction == -1


def test_tank_air_pressure_follows_boyle_eq4():
    # eq. 4: P2 = Pa / (1 - V_ff / V_inner); the paper: 5.3 kg in the 7.24 kg tank -> 3.77 bar
    flow = _integrator(mass=5.3)
    v_inner = PROFILE.tank.inner_volume_m3
    expected = 101325.0 / (1.0 - 5.3 / RHO / v_inner)
    assert flow.air_pressure_pa() == pytest.approx(expected, rel=1e-9)
    assert flow.air_pressure_pa() == pytest.approx(3.77e5, rel=0.01)


def test_estimates_track_the_real_plant_through_a_fill_and_drain():
    """Telemetry made by vbs_sim.Plant (ADC counts with noise, flow pulses) -> converter."""
    plant = Plant(PROFILE, initial_depth_m=10.0, initial_water_mass_kg=2.5, seed=3)
    conv = TelemetryConverter(MODEL, FlowIntegrator(MODEL, 2.5, 0.0, 0.05))
    dt = 0.05
    fill = ActuatorCommand(12.0, 1, True, False)
    drain = ActuatorCommand(12.0, -1, False, True)
    worst_depth, worst_mass = 0.0, 0.0
    for i in range(int(30.0 / dt)):
        cmd = fill if i * dt < 15.0 else drain
        s = plant.step(dt, cmd)
        p, t = conv.convert(frame(t_s=s.t_s, seq=i, adc=plant.sensor_adc_counts(),
                                  pulses=s.flow_pulses, direction=cmd.pump_direction,
                                  fill=cmd.fill_valve_open, drain=cmd.drain_valve_open))
        worst_depth = max(worst_depth, abs(p.depth_m - s.depth_m))
        worst_mass = max(worst_mass, abs(t.water_mass_kg - s.water_mass_kg))
    # depth: one count (0.194 m) + the 1023/1024 scale of eq. 9 (0.1 % of ~20 m) + 4 sigma noise
    assert worst_depth < 0.194 + 0.001 * 25.0 + 4 * 0.002 * 0.4e6 / (RHO * G)
    # mass: a pulse in flight at each end of the count + the sensor's sub-pulse remainder
    assert worst_mass < 3 * PULSE_KG
