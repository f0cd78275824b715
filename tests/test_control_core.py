"""vbs_control on the physics core: metrics, the time-optimal bound, the estimator and the
closed loop (real vbs_sim.Plant, the driver's conversion and BallastAllocator)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from vbs_bringup.closed_loop import Scenario, run_scenario
from vbs_control.bounds import min_time_between_depths, min_time_to_reach_depth
from vbs_control.estimator import DepthEstimator
from vbs_control.metrics import leg_metrics
from vbs_control.model import VehicleModel
from vbs_control.reference import ReferenceTrajectory
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile


@pytest.fixture(scope="module")
def model():
    return VehicleModel.from_profile(load_profile("standalone_vbs"))


# -- metrics on synthetic signals with known answers -------------------------------------
def test_leg_metrics_known_answers_on_synthetic_step():
    t = np.arange(0.0, 100.0, 0.5)
    z = np.where(t < 20.0, t / 2.0, 10.0)          # ramps to 10 m at t = 20 s
    z = z + np.where((t >= 20.0) & (t < 30.0), 0.8 * np.sin(np.pi * (t - 20.0) / 10.0), 0.0)
    fill = (t < 10.0).astype(float)                 # open from the start: one edge (close)
    drain = ((t > 50.0) & (t < 51.0)).astype(float)  # two edges in the hold
    power = np.full_like(t, 20.0)
    m = leg_metrics(t, z, 10.0, pump_power_w=power, fill_valve=fill, drain_valve=drain,
                    tank_pressure_pa=np.linspace(1e5, 2e5, t.size), tolerance_m=0.5)
    assert m.arrival_time_s == pytest.approx(19.0)      # first |e| <= 0.5 at z = 9.5
    assert m.overshoot_m == pytest.approx(0.8, abs=0.01)
    # the sine bump is > 0.5 m until t = 20 + 10 * (1 - asin(0.625)/pi) = 27.85 s -> 28.0
    assert m.settling_time_s == pytest.approx(28.0)
    assert m.pump_energy_j == pytest.approx(20.0 * (t[-1] - t[0]))
    assert m.valve_switchings == 3
    hold_min = (t[-1] - 28.0) / 60.0
    assert m.hold_valve_switchings_per_min == pytest.approx(2 / hold_min)
    assert m.max_tank_pressure_pa == pytest.approx(2e5)
    assert m.hold_rms_m < 0.5


def test_leg_metrics_hold_ends_when_the_next_goal_starts():
    """A leg cut at the next goal's start (t = 60 s, as the bag analysis and the Monte Carlo
    cut them): the sample stamped 60 s already shows the next goal's first valve opening,
    the samples after it are the next leg's. Neither counts in this leg's hold."""
    t = np.arange(0.0, 62.0, 0.5)
    z = np.full_like(t, 10.1)
    fill = ((t > 20.0) & (t < 21.0) | (t >= 60.0)).astype(float)   # 2 hold edges, then 60 s
    drain = ((t >= 60.5) & (t < 61.0)).astype(float)              # the next leg's
    m = leg_metrics(t, z, 10.0, fill_valve=fill, drain_valve=drain, t_end_s=60.0)
    assert m.hold_duration_s == pytest.approx(60.0)
    assert m.hold_valve_switchings_per_min == pytest.approx(2.0)
    assert m.valve_switchings == 3                       # the leg's own: 2 + the one at 60 s
    assert m.duration_s == pytest.approx(60.0)
    # without the leg's end every edge up to the last sample counts
    m_all = leg_metrics(t, z, 10.0, fill_valve=fill, drain_valve=drain)
    assert m_all.hold_valve_switchings_per_min == pytest.approx(5 / (61.5 / 60.0))


def test_leg_metrics_give_no_edge_rate_for_a_hold_of_a_few_seconds():
    """A mission that ends on arrival (the demo's surface leg: 7 edges in a 4.1 s hold) has
    no rate a minute; from MIN_RATE_WINDOW_S of hold on it has one."""
    def hold_of(hold_s):
        t = np.arange(0.0, 10.0 + hold_s + 1e-9, 0.1)
        z = np.where(t < 10.0, 10.0 - t, 0.0)             # arrives at t = 9.5 s (0.5 m)
        fill = ((t > 10.0) & (t < 10.0 + hold_s / 2)).astype(float)   # 2 hold edges
        return leg_metrics(t, z, 0.0, fill_valve=fill)

    assert math.isnan(hold_of(4.1).hold_valve_switchings_per_min)
    m = hold_of(20.0)
    assert m.hold_valve_switchings_per_min == pytest.approx(2 / (m.hold_duration_s / 60.0))


def test_leg_metrics_time_weighted_and_robust_to_nan_and_unsorted_samples():
    t = np.array([0.0, 1.0, 2.0, 10.0, 5.0, np.nan, 3.0])
    z = np.array([10.2, 10.2, 10.2, 10.2, 10.2, 10.2, np.nan])
    m = leg_metrics(t, z, 10.0)
    assert m.arrival_time_s == 0.0 and m.settling_time_s == 0.0
    assert m.hold_rms_m == pytest.approx(0.2)           # constant error: RMS = |e|
    assert m.duration_s == pytest.approx(10.0)
    assert m.valve_switchings == -1 and math.isnan(m.pump_energy_j)


@pytest.mark.parametrize("landing_m, noise_m", [(0.0, 0.0), (0.07, 0.0), (0.07, 0.005)])
def test_leg_metrics_split_hold_rms_at_the_landing(landing_m, noise_m):
    """A braked approach from the 0.5 m entry (constant deceleration: e = e_L - d (1 - t/T)^2
    over T = 6 s, d = 0.5 + e_L), then at rest at e_L for 54 s. The approach's share of
    hold RMS is the window's RMS with e zeroed from the landing: sqrt(int e^2 / 60 s) with
    int_0^T (e_L - d (1-t/T)^2)^2 dt = T (e_L^2 - 2 e_L d / 3 + d^2 / 5); the rest is
    |e_L|. Depth noise of a few mm is no landing (REST_MARGIN_M)."""
    t = np.arange(0.0, 60.0 + 1e-9, 0.1)          # 10 Hz, as the bags' depth
    T, d = 6.0, 0.5 + landing_m
    e = np.where(t < T, landing_m - d * (1.0 - t / T) ** 2, landing_m)
    noise = noise_m * np.random.default_rng(3).standard_normal(t.size)
    m = leg_metrics(t, 30.0 + e + noise, 30.0, tolerance_m=0.5)
    approach = math.sqrt(T * (landing_m**2 - 2 * landing_m * d / 3 + d**2 / 5) / 60.0)
    tol = 1e-3 + 2 * noise_m
    assert m.hold_approach_rms_m == pytest.approx(approach, abs=tol)
    assert m.hold_rest_rms_m == pytest.approx(landing_m, abs=tol)
    assert m.landing_error_m == pytest.approx(landing_m, abs=tol + noise_m)
    assert m.hold_rms_m ** 2 == pytest.approx(
        m.hold_approach_rms_m ** 2 + m.hold_rest_rms_m ** 2 * 54.0 / 60.0, abs=2 * tol)


def test_leg_metrics_never_arrived_is_nan():
    t = np.linspace(0, 10, 11)
    m = leg_metrics(t, np.zeros(11), 5.0)
    assert math.isnan(m.arrival_time_s) and math.isnan(m.settling_time_s)


# -- the time-optimal bound ------------------------------------------------------------
def test_time_optimal_ballast_profile_replayed_on_the_plant_stops_at_target(model):
    """The bound's bang-bang arcs, played open loop on vbs_sim.Plant at full pump voltage,
    end near 10 m at rest: the bound's model is the plant's hydraulics and heave. Tolerance
    0.5 m / 0.05 m/s: open loop, the plant's 0.1 s steps quantise the switch times."""
    b = min_time_between_depths(model, 0.0, 10.0)
    plant = Plant(load_profile("standalone_vbs"), seed=0)
    dt = 0.05
    for sign, duration in zip((1, -1, 1), b.arc_durations_s, strict=True):
        cmd = ActuatorCommand(pump_voltage_v=model.pump.max_voltage_v, pump_direction=sign,
                              fill_valve_open=sign > 0, drain_valve_open=sign < 0)
        for _ in range(int(round(duration / dt))):
            plant.step(dt, cmd)
    assert plant.state.depth_m == pytest.approx(10.0, abs=0.5)
    assert abs(plant.state.heave_velocity_mps) < 0.05


def test_bound_faster_than_paper_open_loop_and_reach_bound_below_stop_bound(model):
    b = min_time_between_depths(model, 0.0, 60.0)
    reach = min_time_to_reach_depth(model, 0.0, 60.0)
    assert reach < b.time_s
    # the paper's open loop with a fixed dB = 2 kg reaches 60 m in 85 s without stopping
    assert b.peak_buoyancy_kg <= 2.5 + 1e-6
    assert 60.0 < b.time_s < 200.0


# -- estimator -------------------------------------------------------------------------
def test_estimator_converges_on_simulated_quantised_data(model):
    """Constant fill on the plant, 10-bit noisy depth: after 30 s the velocity error is
    below 0.03 m/s (about 15 % of the 0.2-0.5 m/s speeds; depth LSB 0.19 m at 10 Hz)."""
    profile = load_profile("standalone_vbs")
    plant = Plant(profile, initial_depth_m=2.0, seed=3)
    est = DepthEstimator(model=model, initial_depth_m=2.0)
    from vbs_sim.sensors import PressureTransducer

    tr = PressureTransducer.from_profile(profile)
    lsb = tr.depth_per_count_m(1025.0, 9.81)
    cmd = ActuatorCommand(12.0, 1, True, False)
    errors = []
    for i in range(600):
        s = plant.step(0.1, cmd if i < 150 else ActuatorCommand())
        est.predict(0.1, s.water_flow_kgps)
        depth = tr.counts_to_depth_m(plant.sensor_adc_counts(), 1025.0, 9.81)
        est.update_depth(depth, lsb**2 / 12 + (0.002 * 0.4e6 / (1025 * 9.81))**2)
        est.update_water_mass(s.water_mass_kg, 1e-4)
        if i >= 300:
            errors.append(est.state.velocity_mps - s.heave_velocity_mps)
    assert np.max(np.abs(errors)) < 0.03
    assert abs(est.state.net_buoyancy_kg - plant.state.net_buoyancy_kg) < 0.05


@pytest.mark.parametrize("floor_m", [0.06, 0.0])
def test_the_estimator_fuses_a_depth_with_at_least_its_noise_floor(model, floor_m):
    """The driver reports the 16x reading's own variance (~0.024 m); the filter fuses a
    depth with at least estimator.depth_noise_floor_m, its tuning (0: the reading's)."""
    def fused(floor, variance):
        est = DepthEstimator(model=model, depth_noise_floor_m=floor)
        for _ in range(3):
            est.update_depth(10.0, variance)
        return est.state.depth_var_m2

    assert fused(floor_m, 0.024 ** 2) == pytest.approx(
        fused(0.0, max(floor_m, 0.024) ** 2), rel=1e-12)
    assert (fused(floor_m, 0.024 ** 2) > fused(0.0, 0.024 ** 2)) == (floor_m > 0.024)


# -- closed loop -----------------------------------------------------------------------
@pytest.mark.parametrize("name", ["cascaded_pid", "sliding_mode"])
def test_closed_loop_arrives_without_overshoot_and_bound_is_below_achieved(name, model):
    run = run_scenario(Scenario("0-10", 0.0, 10.0, hold_s=40.0), name)
    m = run.metrics
    b = min_time_between_depths(model, 0.0, 10.0)
    assert m.overshoot_m < 0.5
    assert abs(m.final_error_m) < 0.5
    # rigorous: nothing reaches the band faster than pushing at the maximum rate
    assert min_time_to_reach_depth(model, 0.0, 9.5) <= m.arrival_time_s
    # the controller settles no faster than the time-optimal move-and-stop enters the band
    i = np.argmax(np.abs(b.depth_m - 10.0) <= 0.5)
    assert b.t_s[i] <= m.settling_time_s + 0.2   # 0.2 s: the 0.1 s control period x 2


def test_no_overshoot_past_the_floor():
    """Setpoint 30 m with the sea floor at 20 m: the controller clamps the setpoint to
    floor - margin and the hull never touches the floor."""
    run = run_scenario(Scenario("floor", 0.0, 30.0, hold_s=40.0), "cascaded_pid",
                       floor_depth_m=20.0, duration_s=120.0)
    height = load_profile("standalone_vbs").vertical_extent_m
    assert np.max(run.depth_m) + height < 20.0


def test_anti_windup_at_tank_limit_no_big_overshoot():
    """The reference may use the whole tank but the controller must stop 0.5 kg short of
    full: its fill is clipped at the tank limit on the way down and the integrator must not
    wind up: overshoot stays below 0.5 m."""
    run = run_scenario(Scenario("windup", 0.0, 30.0, hold_s=40.0), "cascaded_pid",
                       controller_overrides={"reference.buoyancy_fraction": 1.0,
                                             "tank_margin_kg": 0.5})
    assert np.max(run.water_mass_kg) > 4.4          # the (margined) tank limit was reached
    assert run.metrics.overshoot_m < 0.5


def test_safe_mode_drains_and_rises_to_the_surface():
    run = run_scenario(Scenario("safe", 10.0, 10.0, hold_s=0.0), "cascaded_pid",
                       duration_s=90.0, safe_mode_at_s=5.0)
    i5 = np.searchsorted(run.t_s, 6.0)
    assert run.water_mass_kg[-1] < run.water_mass_kg[i5] - 1.0
    assert run.depth_m[-1] < 0.5


@pytest.mark.parametrize("speed_mps", [0.0, 2.3902653468424287e-162, 2.532262781698862e-162,
                                       1e-12, 0.05])
@pytest.mark.parametrize("direction", [1, -1])
def test_braking_rate_is_a_finite_rate_at_any_speed(speed_mps, direction):
    """The reference's effective braking rate at a vanishing speed (an economy ascent to
    the surface reached 1e-161 m/s: the brake's dB steps rounded below 0 and their square
    root turned complex, a TypeError that killed the controller)."""
    ref = ReferenceTrajectory(VehicleModel.from_profile(load_profile("standalone_vbs")))
    u = ref.effective_braking_rate_kgps(1e-3, speed_mps, 2.5, direction)
    assert isinstance(u, float) and math.isfinite(u) and u >= 0.0
