"""Issue 11: the driver's ADC conversion removes the truncation bias. The reading is made as
the Uno makes it (the mean of 16 single 10-bit conversions of the transducer output, each
with the transducer's noise: vbs_sim.sensors' model, as the sim Uno and the HIL harness
sample it); the driver's depth from it is unbiased to < 0.02 m over 0-60 m, and what the
pressure-zero calibration stores is consistent with it."""
from __future__ import annotations

import random

import numpy as np
import pytest
from vbs_drivers.allocator import BallastAllocator
from vbs_drivers.calibration_procedures import PressureZero
from vbs_drivers.interlocks import TankReading
from vbs_drivers.limits import DriverLimits
from vbs_drivers.telemetry import RawTelemetry, convert_pressure, sensor_model
from vbs_sim.calibration import Calibration
from vbs_sim.profile import load_profile
from vbs_sim.sensors import PressureTransducer, voltage_to_adc_counts

PROFILE = load_profile("standalone_vbs")
LIMITS = DriverLimits.from_profile(PROFILE)
TRANSDUCER = PressureTransducer.from_profile(PROFILE)
RHO_G = PROFILE.sea.density_kgpm3 * PROFILE.sea.gravity_mps2
OVERSAMPLE = 16                        # the firmware's OVERSAMPLE
FRAMES = 400                           # frames averaged per depth (the mean error, not noise)
# every 0.5 m plus odd offsets: the truncation error depends on where a depth falls in a count
DEPTHS_M = np.concatenate([np.arange(0.0, 60.01, 0.5), np.arange(0.13, 60.0, 3.7)])


def uno_reading(depth_m: float, rng: random.Random) -> float:
    """The Uno's 16x mean: single conversions floor(V 1024 / 5) of the noisy output."""
    p_abs = PROFILE.sea.atmospheric_pressure_pa + RHO_G * depth_m
    total = sum(voltage_to_adc_counts(TRANSDUCER.voltage_v(p_abs, rng), TRANSDUCER.adc_vref_v,
                                      TRANSDUCER.adc_bits) for _ in range(OVERSAMPLE))
    return total / OVERSAMPLE


def mean_errors(model, seed: int = 11) -> np.ndarray:
    rng = random.Random(seed)
    out = []
    for z in DEPTHS_M:
        depths = [convert_pressure(model, uno_reading(z, rng), OVERSAMPLE).depth_m
                  for _ in range(FRAMES)]
        out.append(np.mean(depths) - z)
    return np.array(out)


def test_mean_depth_error_is_below_2_cm_over_0_to_60_m():
    errors = mean_errors(sensor_model(PROFILE, LIMITS, Calibration()))
    worst = float(np.max(np.abs(errors)))
    # the mean of FRAMES frames still carries noise: 1 sigma of a frame ~0.02 m, so the
    # mean's is ~0.001 m; the bound is the issue's
    assert worst < 0.02, f"worst mean depth error {worst:.4f} m"
    assert abs(float(np.mean(errors))) < 0.01


def test_the_reported_depth_variance_is_the_readings_scatter():
    """What the driver publishes with each depth (PoseWithCovarianceStamped, z z) is the
    scatter of the 16x reading: 400 readings at each of a few depths, their SD pooled,
    against the reported 1 sigma (~0.024 m; it read 0.0595 m, 2.4x, while the 0.41-count
    noise was taken as not dithering the quantiser)."""
    model = sensor_model(PROFILE, LIMITS, Calibration())
    rng = random.Random(5)
    spreads, reported = [], []
    for z in (0.4, 10.13, 30.0, 47.77, 59.5):
        readings = [convert_pressure(model, uno_reading(z, rng), OVERSAMPLE)
                    for _ in range(FRAMES)]
        spreads.append(np.var([p.depth_m for p in readings], ddof=1))
        reported.append(np.mean([p.depth_variance_m2 for p in readings]))
    measured_sd, reported_sd = np.sqrt(np.mean(spreads)), np.sqrt(np.mean(reported))
    # 2000 readings: the pooled SD is known to ~2 %
    assert reported_sd == pytest.approx(measured_sd, rel=0.10), (reported_sd, measured_sd)


def test_the_papers_eq9_conversion_reads_shallow_by_the_half_count():
    """What the bin-centre conversion removes: eq. 9 reads ~0.08 m shallow at the surface
    (half a count, less eq. 9's 1023/1024 scale at depth)."""
    errors = mean_errors(sensor_model(PROFILE, LIMITS, Calibration(), "eq9"))
    assert errors[0] == pytest.approx(-0.078, abs=0.01)
    assert float(np.max(np.abs(errors))) > 0.05


def _pressure_zero(model, rng: random.Random, seconds: float = 2.0) -> PressureZero:
    proc = PressureZero(model, BallastAllocator(PROFILE), seconds)
    reading = TankReading(2.5, PROFILE.sea.atmospheric_pressure_pa, 1.5e5)
    for i in range(int(seconds / 0.1) + 1):
        frame = RawTelemetry(stamp_s=0.1 * i, seq=i, uno_time_ms=100 * i,
                             pressure_adc=uno_reading(0.0, rng),
                             pressure_adc_samples=OVERSAMPLE, flow_pulses=0, pump_pwm=0,
                             pump_direction=0, fill_valve_open=False, drain_valve_open=False,
                             failsafe_active=False, rejected_commands=0)
        proc.step(frame, reading)
    assert proc.done and proc.result.success, proc.result
    return proc


def test_pressure_zero_stores_the_true_zero_and_stays_unbiased():
    rng = random.Random(5)
    model = sensor_model(PROFILE, LIMITS, Calibration())
    proc = _pressure_zero(model, rng, seconds=20.0)
    # the transducer's zero is 0.5 V: the bin-centre mean of 200 frames is within 0.25 mV
    # (0.01 m of sea water) of it
    assert proc.offset_v == pytest.approx(PROFILE.sensor.transducer.offset_v, abs=2.5e-4)
    cal = Calibration()
    proc.apply(cal)
    errors = mean_errors(sensor_model(PROFILE, LIMITS, cal), seed=12)
    assert float(np.max(np.abs(errors))) < 0.02
    # with eq. 9 the stored zero is the half count low (~2.4 mV): consistent only with eq. 9
    proc9 = _pressure_zero(sensor_model(PROFILE, LIMITS, Calibration(), "eq9"), rng, 20.0)
    assert proc.offset_v - proc9.offset_v == pytest.approx(0.5 * 5.0 / 1024, abs=5e-4)
