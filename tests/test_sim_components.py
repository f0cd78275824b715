"""Component models: tank (eq. 3-4), pump curve, valves, level sensor (eq. 6-7), added mass,
sea water, buckling and range helpers; property tests for monotonic/physical behaviour."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vbs_sim.added_mass import ellipsoid_added_mass_kg, lamb_k_factors
from vbs_sim.level import level_from_water_volume_m, water_volume_from_level_m3
from vbs_sim.profile import load_profile
from vbs_sim.profile_schema import LevelSensorParams
from vbs_sim.pump import LPM_PER_M3PS, Pump
from vbs_sim.seawater import SeaWater
from vbs_sim.tank import BallastTank, boyle_pressure_pa, inner_volume_for_buoyancy_m3
from vbs_sim.valves import HydraulicCircuit
from vbs_sim.vehicle_range import optimal_velocity_mps, range_m

PROFILE = load_profile()
TANK = BallastTank.from_params(PROFILE.tank)
PUMP = Pump(PROFILE)
V_IN = PROFILE.tank.inner_volume_m3


def test_eq3_inner_volume_scales_with_buoyancy_over_efficiency():
    assert inner_volume_for_buoyancy_m3(5.0, 0.6906, 1025.0) == pytest.approx(0.0070634, rel=1e-4)
    with pytest.raises(ValueError, match="volumetric_efficiency"):
        inner_volume_for_buoyancy_m3(5.0, 0.0, 1025.0)


@given(v1=st.floats(0.0, 0.99), v2=st.floats(0.0, 0.99))
def test_tank_pressure_rises_monotonically_with_fill(v1, v2):
    lo, hi = sorted((v1 * V_IN, v2 * V_IN))
    p_lo = TANK.air_pressure_pa(lo, TANK.sealed_air_content)
    p_hi = TANK.air_pressure_pa(hi, TANK.sealed_air_content)
    assert p_hi >= p_lo >= PROFILE.tank.air_reference_pressure_pa * (1 - 1e-12)


def test_polytropic_fill_is_stiffer_than_isothermal():
    iso = boyle_pressure_pa(3e-3, V_IN, 101325.0, polytropic_index=1.0)
    adi = boyle_pressure_pa(3e-3, V_IN, 101325.0, polytropic_index=1.4)
    assert adi == pytest.approx(101325.0 * (V_IN / (V_IN - 3e-3)) ** 1.4)
    assert adi > iso


@settings(deadline=None)
@given(fill=st.floats(0.0, 0.95), depth=st.floats(0.0, 100.0))
def test_relief_vent_caps_pressure_and_never_adds_air(fill, depth):
    p_sea = 101325.0 + 1025.0 * 9.81 * depth
    k0 = TANK.sealed_air_content
    k1, vented = TANK.vent(fill * V_IN, k0, p_sea)
    assert k1 <= k0
    assert TANK.air_pressure_pa(fill * V_IN, k1) <= p_sea + TANK.relief_cracking_pressure_pa + 1e-6
    assert vented == (k1 < k0)


def test_pump_gives_4p5_lpm_at_12v_free_flow_and_scales_with_voltage():
    assert PUMP.flow_m3ps(12.0, 0.0) * LPM_PER_M3PS == pytest.approx(4.5)
    assert PUMP.flow_m3ps(9.0, 0.0) * LPM_PER_M3PS == pytest.approx(4.5 * 9 / 12)
    assert PUMP.flow_m3ps(8.0, 0.0) == 0.0                       # below 9 V: stalled
    assert PUMP.flow_m3ps(16.0, 0.0) == PUMP.flow_m3ps(14.0, 0.0)
    assert PUMP.flow_m3ps(12.0, 6.8e5) == 0.0                    # pressure switch


@given(v=st.floats(9.0, 14.0), dp1=st.floats(0.0, 7.0e5), dp2=st.floats(0.0, 7.0e5))
def test_pump_flow_falls_with_the_pressure_it_works_against(v, dp1, dp2):
    lo, hi = sorted((dp1, dp2))
    assert PUMP.flow_m3ps(v, hi) <= PUMP.flow_m3ps(v, lo)


@given(v=st.floats(9.0, 14.0), dp=st.floats(-2.0e5, 6.7e5))
def test_voltage_for_flow_inverts_the_pump_curve(v, dp):
    q = PUMP.flow_m3ps(v, dp)
    assert PUMP.voltage_for_flow(q, dp) == pytest.approx(v, rel=1e-9)


def test_voltage_for_flow_clips_to_the_voltage_range():
    assert PUMP.voltage_for_flow(1.0, 0.0) == PROFILE.pump.max_voltage_v
    assert PUMP.voltage_for_flow(1e-9, 0.0) == PROFILE.pump.min_voltage_v
    assert PUMP.voltage_for_flow(1e-5, 7.0e5) == PROFILE.pump.max_voltage_v


def test_pump_power_is_no_load_plus_hydraulic_over_efficiency():
    q, dp = PUMP.flow_m3ps(12.0, 3e5), 3e5
    assert PUMP.electrical_power_w(12.0, q, dp) == pytest.approx(12.0 * 0.8 + q * dp / 0.35)


def test_passive_flow_only_forward_through_open_paths():
    c = HydraulicCircuit.from_profile(PROFILE)
    p_hi, p_lo = 5e5, 2e5
    q, pump_q, _ = c.flows(0.0, 0, True, False, p_hi, p_lo, 1025.0)   # sea > tank, fill open
    assert q > 0.0 and pump_q == 0.0
    assert c.flows(0.0, 0, False, True, p_hi, p_lo, 1025.0)[0] == 0.0   # drain path blocks
    assert c.flows(0.0, 0, False, True, p_lo, p_hi, 1025.0)[0] < 0.0    # tank > sea: out
    assert c.flows(0.0, 0, False, False, p_hi, p_lo, 1025.0)[0] == 0.0
    # orifice law: Q ~ C_d A sqrt(2 dp / rho) well above the laminar transition
    area = math.pi * PROFILE.valves.orifice_diameter_m ** 2 / 4
    assert q == pytest.approx(0.61 * area * math.sqrt(2 * 3e5 / 1025.0), rel=0.01)


def test_level_eq6_reduces_to_the_spherical_cap_and_hemisphere():
    lv = LevelSensorParams(tank_inner_radius_m=0.153, datum_radius_m=0.153,
                           sensor_height_m=0.0, rod_radius_m=0.0, float_volume_m3=0.0)
    r = 0.153
    for h in (0.02, 0.08, 0.153):
        assert water_volume_from_level_m3(h, lv) == pytest.approx(math.pi * h * h * (3 * r - h)
                                                                  / 3, rel=1e-12)
    assert water_volume_from_level_m3(r, lv) == pytest.approx(2 / 3 * math.pi * r ** 3)
    assert level_from_water_volume_m(water_volume_from_level_m3(0.1, lv), lv) == pytest.approx(
        0.1, abs=1e-8)


def test_level_eq6_subtracts_the_rod_and_float():
    base = LevelSensorParams(tank_inner_radius_m=0.153, datum_radius_m=0.153,
                             sensor_height_m=0.0, rod_radius_m=0.0, float_volume_m3=0.0)
    rod = LevelSensorParams(tank_inner_radius_m=0.153, datum_radius_m=0.153,
                            sensor_height_m=0.01, rod_radius_m=0.004, float_volume_m3=2e-5)
    diff = water_volume_from_level_m3(0.1, base) - water_volume_from_level_m3(0.1, rod)
    assert diff == pytest.approx(math.pi * 0.004 ** 2 * 0.09 + 2e-5, rel=1e-9)


def test_added_mass_of_a_sphere_is_half_the_displaced_mass():
    assert lamb_k_factors(1.0, 1.0) == (0.5, 0.5)
    k1, k2 = lamb_k_factors(1.0, 0.99999)
    assert k1 == pytest.approx(0.5, abs=1e-3) and k2 == pytest.approx(0.5, abs=1e-3)


def test_slender_ellipsoid_axial_added_mass_is_small_transverse_near_one():
    k1, k2 = lamb_k_factors(3.0, 0.426)
    assert k1 < 0.05 and 0.9 < k2 < 1.0
    # Fossen's table for L/D = 7: k1 ~ 0.036, k2 ~ 0.93
    assert k1 == pytest.approx(0.036, abs=0.002) and k2 == pytest.approx(0.93, abs=0.01)
    assert ellipsoid_added_mass_kg(3.0, 0.426, 1025.0, axial=False) > 250.0


def test_gsw_density_increases_with_depth_and_pressure_is_integrated():
    sea = SeaWater(load_profile(overrides={"sea.density_model": "gsw"}).sea)
    rho = [sea.density_kgpm3(z) for z in (0.0, 30.0, 60.0, 150.0)]
    assert all(a < b for a, b in zip(rho, rho[1:], strict=False))
    const = SeaWater(PROFILE.sea)
    assert const.density_kgpm3(60.0) == 1025.0
    assert const.pressure_pa(10.0) == pytest.approx(101325.0 + 1025.0 * 9.81 * 10.0)
    assert sea.pressure_pa(250.0) > sea.pressure_pa(200.0)              # beyond the table


def test_range_peaks_at_the_optimal_velocity_with_hotel_load():
    k, ph = 524.8, 13.76
    u_star = optimal_velocity_mps(k, ph)
    assert float(range_m(70e3, u_star, k, ph)) > float(range_m(70e3, u_star * 1.1, k, ph))
    assert float(range_m(70e3, u_star, k, ph)) > float(range_m(70e3, u_star * 0.9, k, ph))
