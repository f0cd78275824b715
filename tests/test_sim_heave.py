"""Heave dynamics (eq. 13-18) against exact solutions, and the batch form against the scalar."""
import math

import numpy as np
import pytest
from vbs_sim.batch import BatchParams, simulate_dives
from vbs_sim.heave import (
    HeaveParams,
    cap_fraction,
    drag_power_w,
    exact_depth_m,
    exact_velocity_mps,
    heave_acceleration_mps2,
    rk4_step,
    simulate_constant_buoyancy,
    submerged_volume_m3,
    terminal_velocity_mps,
)
from vbs_sim.profile import load_profile


@pytest.fixture(scope="module")
def profile():
    return load_profile("standalone_vbs")


@pytest.fixture(scope="module")
def heave(profile):
    return HeaveParams.from_profile(profile)


def _error_at(t_end, dt, d_b, p):
    _, z, w = simulate_constant_buoyancy(d_b, p, t_end, dt)
    return abs(z[-1] - exact_depth_m(t_end, d_b, p)), abs(w[-1] - exact_velocity_mps(t_end, d_b, p))


def test_rk4_converges_with_fourth_order_to_the_exact_log_cosh_solution(heave):
    # Halving dt must divide the error by ~2^4 = 16; accept an observed order 3.6-4.4
    # (the asymptotic regime is reached at these dt: tau = 1.35 s >> dt).
    errs = [_error_at(4.0, dt, 2.0, heave) for dt in (0.4, 0.2, 0.1)]
    for (ez0, ew0), (ez1, ew1) in zip(errs, errs[1:], strict=False):
        assert 3.6 < math.log2(ez0 / ez1) < 4.4
        assert 3.6 < math.log2(ew0 / ew1) < 4.4


def test_rk4_at_the_plant_rate_is_accurate_to_micrometres(heave):
    ez, ew = _error_at(120.0, 0.01, 1.0, heave)
    assert ez < 1e-6 and ew < 1e-8


def test_drag_power_equals_buoyancy_power_at_terminal_velocity(heave):
    for d_b in (0.5, 1.0, 2.0):
        w_t = terminal_velocity_mps(d_b, heave)
        assert heave_acceleration_mps2(w_t, d_b, heave) == pytest.approx(0.0, abs=1e-12)
        assert drag_power_w(w_t, heave) == pytest.approx(d_b * 9.81 * w_t, rel=1e-12)


def test_light_body_rises_with_negative_terminal_velocity(heave):
    assert terminal_velocity_mps(-1.0, heave) == pytest.approx(-terminal_velocity_mps(1.0, heave))
    z, w = 10.0, 0.0
    for _ in range(3000):
        z, w = rk4_step(z, w, 0.01, -1.0, heave)
    assert w == pytest.approx(terminal_velocity_mps(-1.0, heave), rel=1e-6)


def test_cap_fraction_is_zero_to_one_and_half_at_mid_height():
    assert cap_fraction(0.0) == 0.0 and cap_fraction(1.0) == 1.0
    assert cap_fraction(0.5) == pytest.approx(0.5)
    assert cap_fraction(-1.0) == 0.0 and cap_fraction(2.0) == 1.0


def test_submerged_volume_is_full_below_the_surface_and_shrinks_above(heave):
    assert submerged_volume_m3(0.0, heave) == heave.displaced_volume_m3
    assert submerged_volume_m3(-0.1, heave) < heave.displaced_volume_m3
    half = submerged_volume_m3(-heave.vertical_extent_m / 2, heave)
    assert half == pytest.approx(heave.displaced_volume_m3 / 2)


def test_batch_matches_scalar_rk4_and_exact_arrival_times(profile, heave):
    p = BatchParams.from_profile(profile, [1.0, 1.5, 2.0], surface=False)
    r = simulate_dives(p, 30.0, 0.01, z0_m=1.0)
    for i, d_b in enumerate((1.0, 1.5, 2.0)):
        _, z, w = simulate_constant_buoyancy(d_b, heave, 30.0, 0.01, z0_m=1.0)
        assert r.depth_m[-1, i] == pytest.approx(z[-1], abs=1e-9)
        assert r.velocity_mps[-1, i] == pytest.approx(w[-1], abs=1e-12)
    t = simulate_dives(p, 130.0, 0.05).time_to_depth_s(60.0)
    assert t == pytest.approx([122.75, 100.23, 86.80], abs=0.02)


def test_batch_light_dives_float_at_their_waterline(profile):
    # Light by dB: the emerged cap must displace |dB| / rho (static equilibrium).
    p = BatchParams.from_profile(profile, [-0.5, -1.5, -2.5])
    r = simulate_dives(p, 80.0, 0.05, z0_m=5.0, record_every=10)
    z_end = r.depth_m[-1]
    h = profile.vertical_extent_m
    emerged = np.array([cap_fraction(-z / h) for z in z_end]) * profile.hull.displaced_volume_m3
    assert emerged * 1025.0 == pytest.approx([0.5, 1.5, 2.5], abs=0.01)
    assert np.all(z_end < 0.0) and np.all(z_end > -h)
    assert np.all(r.depth_m >= -h)                 # never out of the water


def test_batch_floor_stops_heavy_dives(profile):
    p = BatchParams.from_profile(profile, [2.0, 2.0])
    p = BatchParams(**{**p.__dict__, "floor_depth_m": 20.0})
    r = simulate_dives(p, 40.0, 0.05)
    assert np.max(r.depth_m) == pytest.approx(20.0 - profile.vertical_extent_m)
    assert np.all(r.velocity_mps[-1] == 0.0)
