"""The emergency-drain stop depth and the no-return depth (vbs_sim.no_return) against the
plant itself: the same drain (drain valve open, pump at 14 V after a 2 s delay) run on
vbs_sim.plant.Plant (RK4, the full hydraulic circuit) from a steady descent."""
import math

import numpy as np
import pytest
from vbs_sim.heave import HeaveParams, terminal_velocity_mps
from vbs_sim.no_return import DrainModel, RecoveryEnvelope
from vbs_sim.plant import IDLE, ActuatorCommand, Plant
from vbs_sim.profile import load_profile

PROFILE = load_profile("standalone_vbs")
DRAIN = ActuatorCommand(PROFILE.pump.max_voltage_v, -1, False, True)
DELAY_S = 2.0


def plant_stop_depth(depth_m: float, excess_kg: float, limit_m: float = 150.0) -> float:
    """The same emergency drain on the plant: deepest point, inf past limit_m."""
    w_t = terminal_velocity_mps(excess_kg, HeaveParams.from_profile(PROFILE))
    plant = Plant(PROFILE, initial_depth_m=depth_m,
                  initial_water_mass_kg=PROFILE.neutral_water_mass_kg + excess_kg, seed=0,
                  initial_heave_velocity_mps=w_t)
    t, deepest = 0.0, depth_m
    while t < 900.0:
        s = plant.step(0.1, DRAIN if t >= DELAY_S else IDLE)
        t += 0.1
        deepest = max(deepest, s.depth_m)
        if t > DELAY_S and s.heave_velocity_mps < 0.0:
            return deepest
        if s.depth_m > limit_m:
            return math.inf
    return math.inf


@pytest.fixture(scope="module")
def model():
    return DrainModel.from_profile(PROFILE)


@pytest.mark.parametrize("depth_m,excess_kg", [(10.0, 0.5), (30.0, 2.0), (40.0, 1.5),
                                               (50.0, 1.0), (55.0, 0.25), (60.0, 0.1)])
def test_stop_depth_matches_the_plant_within_half_a_metre(model, depth_m, excess_kg):
    # Euler at 0.1 s against the plant's RK4: 0.5 m covers the integrator difference
    expected = plant_stop_depth(depth_m, excess_kg)
    got = float(model.stop_depths_m(depth_m, excess_kg, delay_s=DELAY_S))
    assert math.isfinite(expected) and got == pytest.approx(expected, abs=0.5)


@pytest.mark.parametrize("depth_m,excess_kg", [(40.0, 2.0), (55.0, 1.0), (60.0, 0.5)])
def test_lost_where_the_plant_never_stops(model, depth_m, excess_kg):
    assert math.isinf(plant_stop_depth(depth_m, excess_kg))
    assert math.isinf(float(model.stop_depths_m(depth_m, excess_kg, delay_s=DELAY_S)))


def test_a_light_or_neutral_vehicle_stops_where_it_is(model):
    stops = model.stop_depths_m(np.array([0.0, 30.0, 60.0]), 0.0, delay_s=DELAY_S)
    assert np.allclose(stops, [0.0, 30.0, 60.0], atol=1e-9)


def test_envelope_lookup_is_never_shallower_than_the_model():
    env = RecoveryEnvelope.from_profile(PROFILE)
    model = DrainModel.from_profile(PROFILE)
    rng = np.random.default_rng(3)
    depths = rng.uniform(0.0, 80.0, 300)
    excess = rng.uniform(0.01, 2.4, 300)
    exact = model.stop_depths_m(depths, excess, delay_s=env.delay_s)
    for z, e, x in zip(depths, excess, exact, strict=True):
        assert env.stop_depth_m(float(z), float(e)) >= x - 1e-9, (z, e)


def test_no_return_depth_falls_with_the_excess_mass():
    env = RecoveryEnvelope.from_profile(PROFILE)
    depths = [env.no_return_depth_m(e) for e in (0.1, 0.25, 0.5, 1.0, 2.0)]
    assert depths == sorted(depths, reverse=True)
    # the numbers the controller and driver plan with, as the plant shows them
    assert 60.0 <= env.no_return_depth_m(0.5) <= 62.0      # plant: 60 m lost, 55 m stops
    assert env.no_return_depth_m(0.0) == math.inf
    assert env.max_excess_kg(50.0, 60.0) == pytest.approx(0.65, abs=0.06)
    assert env.max_excess_kg(59.5, 60.0) == 0.0
