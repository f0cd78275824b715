"""The paper's printed numbers, recomputed from its own equations and parameters.

Tolerances: a printed value with k significant digits is matched to half a unit of its last
digit, unless the report documents that it does not follow from the paper's equations; then
the test pins the size of the discrepancy instead (both numbers are in report/report.md).
"""
import math

import pytest
from vbs_sim.added_mass import heave_added_mass_kg
from vbs_sim.buckling import critical_pressure_pa
from vbs_sim.energy import propeller_energy_j, saving_fraction, vbs_energy_j
from vbs_sim.heave import HeaveParams, exact_time_to_depth_s, terminal_velocity_mps
from vbs_sim.profile import load_profile
from vbs_sim.sensors import depth_per_count_m
from vbs_sim.stability import centre_of_gravity_m
from vbs_sim.tank import boyle_pressure_pa, inner_volume_for_buoyancy_m3
from vbs_sim.vehicle_range import effective_drag_coefficient, max_range_m, range_m


@pytest.fixture(scope="module")
def profile():
    return load_profile("standalone_vbs")


@pytest.fixture(scope="module")
def heave(profile):
    return HeaveParams.from_profile(profile)


@pytest.mark.parametrize("name", ["ASTM A36 steel", "Ti-6Al-4V", "Al 7178-T6", "GFRP"])
def test_table1_critical_pressure_matches_paper(profile, name):
    m = profile.material(name)
    p_cr = critical_pressure_pa(m.elastic_modulus_pa, m.poisson_ratio,
                                profile.tank.shell_thickness_m, profile.tank.shell_mean_radius_m)
    # Table 1 prints 0.1 MPa: match to half of that.
    assert p_cr == pytest.approx(m.paper_critical_pressure_pa, abs=0.05e6)


def test_table2_neutral_mass_is_rho_times_displaced_volume(profile):
    assert profile.neutral_mass_kg == pytest.approx(26.65, abs=0.005)


def test_terminal_velocity_matches_table2_for_1_and_1p5_kg(heave):
    # printed 0.49 and 0.6 (two digits): +-0.005 m/s
    assert terminal_velocity_mps(1.0, heave) == pytest.approx(0.49, abs=0.005)
    assert terminal_velocity_mps(1.5, heave) == pytest.approx(0.60, abs=0.006)


def test_terminal_velocity_for_2kg_is_0p699_not_the_printed_0p71(heave):
    # eq. 17 gives sqrt(2 dB g / (C_D rho A_p)) = 0.699 m/s; the paper prints 0.71
    # (1.6 % higher; 0.71/0.49 = 1.45 is not sqrt(2) = 1.414, so no single drag law gives
    # all three printed values). Pin the computed value and the size of the gap.
    w = terminal_velocity_mps(2.0, heave)
    assert w == pytest.approx(math.sqrt(2 * 2.0 * 9.81 / (0.8 * 1025 * 0.098)), rel=1e-12)
    assert w == pytest.approx(0.6988, abs=0.0005)
    assert 0.01 < (0.71 - w) / 0.71 < 0.02


def test_arrival_time_at_60m_with_1kg_matches_paper(heave):
    # printed 122 s; exact ln-cosh solution 122.75 s: within 1 s (figure reading)
    assert exact_time_to_depth_s(60.0, 1.0, heave) == pytest.approx(122.0, abs=1.0)


def test_arrival_time_at_60m_with_2kg_is_86p8_vs_printed_85(heave):
    # 86.8 s from the equations; the paper's 85 s is what its 0.71 m/s would give
    # (60/0.71 + tau ln 2 = 85.4 s). Gap 2.1 %: pin it within 2.5 %.
    t = exact_time_to_depth_s(60.0, 2.0, heave)
    assert t == pytest.approx(86.80, abs=0.05)
    assert t == pytest.approx(85.0, rel=0.025)
    assert 60.0 / 0.71 + math.log(2) * 1.35 == pytest.approx(85.0, abs=0.5)


def test_tank_pressure_after_5p3kg_in_7p24kg_tank_is_3p77_bar(profile):
    rho = profile.surface_density_kgpm3
    p = boyle_pressure_pa(5.3 / rho, 7.24 / rho, profile.tank.air_reference_pressure_pa)
    # P_a = 101325 Pa gives 3.781 bar; the printed 3.77 follows from P_a = 1.01 bar.
    assert p == pytest.approx(3.77e5, rel=0.005)
    assert boyle_pressure_pa(5.3 / rho, 7.24 / rho, 1.01e5) == pytest.approx(3.77e5, rel=5e-4)


def test_tank_volume_0p0071_m3_holds_the_7p24kg_capacity(profile):
    # eq. 3 with eta_v = 1 and dB = 7.24 kg: 0.00706 m^3, the text's 0.0071 rounded
    v = inner_volume_for_buoyancy_m3(7.24, 1.0, 1025.0)
    assert v == pytest.approx(0.0071, abs=0.00005)
    assert profile.tank.inner_volume_m3 == pytest.approx(v, rel=1e-4)


def test_usable_water_range_gives_5kg_buoyancy_capacity(profile):
    assert profile.max_water_mass_kg == pytest.approx(5.0, abs=0.01)
    assert profile.neutral_water_mass_kg == pytest.approx(2.5, abs=0.01)


def test_energy_saving_at_60m_with_2kg_is_about_20_percent(profile, heave):
    d = profile.design
    e_vbs = vbs_energy_j(2.0, 60.0, 9.81)
    # at the paper's printed 0.71 m/s and at the computed terminal velocity
    savings = []
    for w in (0.71, terminal_velocity_mps(2.0, heave)):
        e_prop = propeller_energy_j(w, 60.0, 1025.0, 0.8, 0.098, d.propeller_efficiency,
                                    d.propeller_no_load_energy_j)
        savings.append(float(saving_fraction(e_vbs, e_prop)))
    assert e_vbs == pytest.approx(1177.2, abs=0.1)
    assert savings[0] == pytest.approx(0.245, abs=0.005)
    assert savings[1] == pytest.approx(0.222, abs=0.005)
    assert all(0.2 <= s <= 0.25 for s in savings)        # "around 20 %"


def test_energy_saving_decreases_with_depth_towards_one_minus_eta(profile, heave):
    # At terminal velocity eq. 20's drag term is dB g H / eta: the saving tends to 1 - eta
    # from above as H grows (the paper says it increases with depth: it does not).
    d = profile.design
    w = terminal_velocity_mps(2.0, heave)
    depths = [10.0, 60.0, 100.0, 1000.0]
    s = [float(saving_fraction(vbs_energy_j(2.0, h, 9.81),
                               propeller_energy_j(w, h, 1025.0, 0.8, 0.098,
                                                  d.propeller_efficiency,
                                                  d.propeller_no_load_energy_j)))
         for h in depths]
    assert all(a > b for a, b in zip(s, s[1:], strict=False))
    assert s[-1] == pytest.approx(1.0 - d.propeller_efficiency, abs=0.002)


def test_depth_quantisation_is_0p19m_per_count():
    assert depth_per_count_m(5.0, 1023, 0.4, 1025.0, 9.81) == pytest.approx(0.1944, abs=5e-4)


def test_prolate_ellipsoid_added_mass_is_within_4_percent_of_table2(profile):
    # axial Lamb k1 for the equivalent ellipsoid (L 0.398 m, D 0.353 m): 11.53 kg vs 11.2 kg
    m_a = heave_added_mass_kg(profile.hull, 1025.0)
    assert m_a == pytest.approx(11.53, abs=0.02)
    assert abs(m_a - 11.2) / 11.2 < 0.04


def test_range_without_hotel_load_from_eq1_vs_printed_values():
    # eq. 1-2 with A_p 1.28 m^2 give 457/610/762 m at 0.25 m/s; the paper prints
    # 560/740/930 m (22 % more), which needs K_edc ~ 430 W s^3/m^3 (A_p ~ 1.05 m^2).
    auv = load_profile("auv_3m")
    k = effective_drag_coefficient(1025.0, auv.hull.projected_area_m2, 0.8)
    assert k == pytest.approx(524.8, abs=0.1)
    r = range_m([15e3, 20e3, 25e3], 0.25, k)
    assert r == pytest.approx([457.3, 609.8, 762.2], abs=0.2)
    for computed, printed in zip(r, auv.design.paper_range_at_025_mps_m, strict=True):
        assert 0.17 < (printed - computed) / printed < 0.19


def test_derived_hotel_load_reproduces_the_800m_and_200m_statements():
    auv = load_profile("auv_3m")
    k = effective_drag_coefficient(1025.0, 1.28, 0.8)
    p_h = auv.design.range_hotel_load_w
    assert max_range_m(70e3, k, p_h) == pytest.approx(800.0, rel=0.01)
    assert float(range_m(70e3, 0.8, k, p_h)) == pytest.approx(200.0, rel=0.02)


def test_centre_of_gravity_eq12_of_the_assumed_components(profile):
    # The paper lists no component masses: the profile's are assumptions (README), so this
    # checks eq. 12 by hand and the stability verdict, not a paper number.
    comps = profile.design.stability_components
    moment = sum(c.mass_kg * c.z_m for c in comps)
    total = sum(c.mass_kg for c in comps)
    assert centre_of_gravity_m(comps) == pytest.approx(moment / total, rel=1e-12)
    assert centre_of_gravity_m(comps) > 0.0                 # CG below CB: statically stable
    assert total == pytest.approx(profile.neutral_mass_kg, abs=0.01)
