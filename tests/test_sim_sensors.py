"""Pressure transducer chain (eq. 8-11) and the hall flow sensor."""
import random
import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vbs_sim.profile import load_profile
from vbs_sim.sensors import (
    FlowSensor,
    PressureTransducer,
    adc_to_voltage,
    depth_per_count_m,
    pressure_to_depth_m,
    voltage_to_adc_counts,
    voltage_to_pressure_pa,
)

RHO, G, P_ATM = 1025.0, 9.81, 101325.0


def test_eq9_full_scale_count_is_5_volts():
    assert adc_to_voltage(1023) == pytest.approx(5.0)
    assert adc_to_voltage(0) == 0.0


def test_eq10_slope_is_0p4_mpa_per_volt_above_the_offset():
    assert voltage_to_pressure_pa(1.5, 0.5) == pytest.approx(0.4e6)
    assert voltage_to_pressure_pa(0.5, 0.5) == 0.0


def test_eq11_depth_of_60m_of_sea_water():
    assert pressure_to_depth_m(RHO * G * 60.0, RHO, G) == pytest.approx(60.0)


def test_one_count_is_0p194m_of_depth():
    assert depth_per_count_m() == pytest.approx(5.0 / 1023 * 0.4e6 / (RHO * G), rel=1e-12)
    assert depth_per_count_m() == pytest.approx(0.194, abs=0.001)


NOISE_FREE = PressureTransducer.from_profile(
    load_profile(overrides={"sensor.transducer.noise_std_v": 0.0}))


@settings(deadline=None)
@given(depth=st.floats(0.0, 150.0))
def test_noise_free_chain_recovers_depth_within_one_count(depth):
    t = NOISE_FREE
    counts = t.adc_counts(P_ATM + RHO * G * depth)
    # floor quantisation (datasheet) loses up to one count; eq. 9's 5/1023 (vs the ADC's
    # 5/1024) reads high by counts/1023 of a count: error in [-1, counts/1023] counts
    err = t.counts_to_depth_m(counts, RHO, G) - depth
    step = depth_per_count_m()
    assert -step - 1e-9 <= err <= step * counts / 1023 + 1e-9


def test_adc_clips_to_its_range():
    assert voltage_to_adc_counts(-0.3) == 0
    assert voltage_to_adc_counts(5.2) == 1023
    assert voltage_to_adc_counts(2.5) == 512


def test_oversampling_with_noise_reduces_reading_spread():
    prof = load_profile(overrides={"sensor.transducer.noise_std_v": 0.01})
    single = PressureTransducer.from_profile(prof)
    over = PressureTransducer(**{**single.__dict__, "oversample": 16})
    p = P_ATM + RHO * G * 30.0
    rng = random.Random(7)
    s1 = statistics.pstdev(single.adc_counts(p, rng) for _ in range(400))
    s16 = statistics.pstdev(over.adc_counts(p, rng) for _ in range(400))
    # 1/sqrt(16) = 0.25 in theory; allow up to 0.4 for quantisation and sampling scatter
    assert s16 < 0.4 * s1


def test_transducer_output_is_clipped_to_its_supply():
    t = PressureTransducer.from_profile(load_profile())
    assert t.ideal_voltage_v(P_ATM + RHO * G * 500.0) == 5.0
    assert t.ideal_voltage_v(P_ATM) == pytest.approx(0.5)


def test_flow_sensor_gives_450_pulses_per_litre_in_either_direction():
    f = FlowSensor(450.0)
    for _ in range(100):
        f.update(+1.0e-5, 0.1)          # 1 L in total
    for _ in range(100):
        f.update(-1.0e-5, 0.1)          # 1 L back out
    assert f.pulses == 900
    assert f.volume_m3(450) == pytest.approx(1.0e-3)


def test_flow_sensor_misses_flow_below_its_threshold():
    f = FlowSensor(450.0, min_flow_lpm=1.0)
    f.update(0.5 / 60000.0 * 10.0, 10.0)   # 0.5 L/min for 10 s
    assert f.pulses == 0
    f.update(2.0 / 60000.0 * 10.0, 10.0)   # 2 L/min for 10 s: 1/3 L
    assert f.pulses == 150
