"""vbs_control's goal/mode logic (depth_loop.DepthLoop, the node's code) and what it relies
on: the surface-aware estimator, the heaviness cap from the no-return envelope, the leg
energies, the respawn state. Closed-loop cases run vbs_bringup.closed_loop, which drives the
same DepthLoop the node does."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from driver_rig import FRAME_S, PROFILE, LoopController, Rig
from vbs_bringup.closed_loop import Action, Scenario, run_scenario, simulate
from vbs_control.bounds import min_time_between_depths
from vbs_control.depth_loop import CMD_RATE, MODE_DEPTH, MODE_IDLE, DepthLoop
from vbs_control.estimator import DepthEstimator
from vbs_control.leg_energy import LegEnergy
from vbs_control.loop_config import LoopConfig
from vbs_control.model import VehicleModel
from vbs_control.recovery import heaviness_cap
from vbs_sim.no_return import DrainModel
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile

from vbs_control import brake_step
from vbs_control import goal_events as ge


@pytest.fixture(scope="module")
def profile():
    return load_profile("standalone_vbs")


@pytest.fixture(scope="module")
def model(profile):
    return VehicleModel.from_profile(profile)


# -- estimator at the surface ------------------------------------------------------------
def test_estimator_refuses_a_zero_count_first_frame_and_starts_from_the_first_valid(model):
    est = DepthEstimator(model=model)
    est.update_depth(-19.9, 1e-3)                 # a frame of 0 ADC counts
    assert not est.started and est.rejected_depth_samples == 1
    est.predict(0.1, 0.0)
    est.update_depth(12.3, 1e-3)
    assert est.started and est.state.depth_m == pytest.approx(12.3)


def test_bias_stays_frozen_while_pinned_at_the_surface_reading_above_zero(model):
    """The 10-bit reading at the surface is ~0.05 m above zero (ADC truncation): 120 s of it
    must not teach the bias a lightness (the cause of the graph's 54 s first goal). 1 g:
    nothing but the flow count may move dB while pinned."""
    est = DepthEstimator(model=model)
    rng = np.random.default_rng(0)
    for _ in range(1200):
        est.predict(0.1, 0.0)
        est.update_depth(-0.05 + 0.02 * rng.standard_normal(), 6e-4)
        est.update_water_mass(model.neutral_water_mass_kg, 1e-4)
    s = est.state
    assert s.pinned and s.depth_m == 0.0 and s.velocity_mps == 0.0
    assert abs(s.buoyancy_bias_kg) < 1e-3 and abs(s.net_buoyancy_kg) < 1e-3


def test_pinned_light_vehicle_floats_at_its_waterline_and_sinks_when_heavy(model):
    """Drained by 0.5 kg at the surface: the hull top floats above the water (partial
    emergence, z < 0); filled back past neutral the hull is released (heavy: the model
    says it sinks), and as the readings stay at the surface, the bias learns the lightness
    it now can observe."""
    n = model.neutral_water_mass_kg
    est = DepthEstimator(model=model, initial_water_mass_kg=n - 0.5)
    for _ in range(20):
        est.predict(0.1, 0.0)
        est.update_depth(-0.05, 6e-4)
        est.update_water_mass(n - 0.5, 1e-4)
    assert est.state.pinned and est.state.depth_m == pytest.approx(
        model.emerged_depth_m(-0.5)) and est.state.depth_m < -0.01
    for i in range(100):                           # fill at 0.1 kg/s for 10 s
        est.predict(0.1, 0.1)
        est.update_depth(-0.05, 6e-4)
        est.update_water_mass(n - 0.5 + 0.01 * (i + 1), 1e-4)
    assert not est.state.pinned and est.state.net_buoyancy_kg > 0.0
    assert est.state.buoyancy_bias_kg < -0.1


@pytest.mark.parametrize("idle_s", [0.5, 20.0, 60.0])
def test_goal_after_an_idle_at_the_surface_arrives_as_from_t0(idle_s):
    """The graph-vs-bench gap (issue 11): idle at the surface with the sim Uno's 16x
    reading and a 0-count first frame, then a 10 m goal: the same arrival as from t = 0
    (0.3 s: three control periods) and overshoot < 0.5 m."""
    runs = [run_scenario(Scenario("idle", 0.0, 10.0, idle_s=s, hold_s=20.0,
                                  first_frame_zero=True)) for s in (0.0, idle_s)]
    base, after = (r.metrics for r in runs)
    assert after.arrival_time_s == pytest.approx(base.arrival_time_s, abs=0.3)
    assert after.overshoot_m < 0.5


# -- estimator in transit ----------------------------------------------------------------
@pytest.mark.parametrize("start_m,target_m,seed", [(0.0, 30.0, 3), (60.0, 20.0, 1)])
def test_net_buoyancy_estimate_is_within_grams_once_the_valves_close(start_m, target_m, seed):
    """The nominal plant has no buoyancy bias: whenever the valves have been closed for a
    period (a brake's end, the hold), the dB estimate is within 3.5 g of the plant's (from
    30 s on: the filter's start). Two things made the bias absorb the flow and the hold start
    4-8 g off: the tank count, stamped one period after the estimate's time while water
    flowed, was compared with the water before that period (-9 g of bias while filling, +10 g
    while draining), and the inertia left out the tank's water (eq. 15: +-2 kg, +-5 %)."""
    r = run_scenario(Scenario("transit", start_m, target_m, hold_s=20.0, seed=seed),
                     "cascaded_pid")
    closed = (r.fill_valve < 0.5) & (r.drain_valve < 0.5)
    # row i: the estimate at t_s[i], the plant after the period (t_s[i + 1]): align them
    err_kg = r.est_net_buoyancy_kg[1:] - r.net_buoyancy_kg[:-1]
    sel = closed[1:] & closed[:-1] & (r.t_s[1:] > 30.0)
    assert sel.sum() > 100
    assert np.max(np.abs(err_kg[sel])) < 3.5e-3


def test_inertia_counts_the_tank_water(model):
    """Eq. 15: m + m_a with the water in the tank (the estimator's eq. 17)."""
    w0 = model.neutral_water_mass_kg
    assert model.inertia_at_kg(w0) == pytest.approx(model.inertia_kg)
    assert model.inertia_at_kg(w0 + 2.0) - model.inertia_at_kg(w0) == pytest.approx(
        2.0 * model.inertia_scale)


# -- goals: preemption, cancel, events ---------------------------------------------------
def _truth(run, t0):
    i = int(np.searchsorted(run.t_s, t0))
    return run.depth_m[i], run.true_velocity_mps[i], run.water_mass_kg[i]


def _min_stop(profile, z, w, water):
    plant = Plant(profile, initial_depth_m=z, initial_water_mass_kg=water, seed=0,
                  initial_heave_velocity_mps=w)
    deepest = z
    for _ in range(3000):
        s = plant.step(0.1, ActuatorCommand(profile.pump.max_voltage_v, -1, False, True))
        deepest = max(deepest, s.depth_m)
        if s.heave_velocity_mps <= 0.0:
            return deepest
    return deepest


@pytest.mark.parametrize("t_cancel", [8.0, 25.0])
def test_cancel_brakes_at_full_rate_and_holds_where_it_stops(profile, t_cancel):
    """A 30 m goal canceled mid-travel: the vehicle stops within 1 m of the shortest stop
    the pump allows from the true state (full-voltage drain replayed on the plant) and holds
    there (the last 40 s within 0.5 m); the goal ends CANCELED."""
    acts = [Action(0.0, "goal", ge.GoalSpec(30.0, 1e6, 0.5, 1e6), goal_id="a"),
            Action(t_cancel, "cancel")]
    run = simulate(acts, t_cancel + 120.0)
    stop = _min_stop(profile, *_truth(run, t_cancel))
    after = run.depth_m[run.t_s >= t_cancel]
    assert np.max(after) <= stop + 1.0
    tail = run.depth_m[run.t_s >= run.t_s[-1] - 40.0]
    assert np.max(tail) - np.min(tail) < 0.5
    assert [e.name for e in run.events] == ["accepted", "canceled"]
    assert run.results["a"].outcome == ge.EVENT_CANCELED and not run.results["a"].success


def test_preempting_goal_reverses_smoothly_and_events_say_so(profile):
    acts = [Action(0.0, "goal", ge.GoalSpec(30.0, 1e6, 0.5, 1e6), goal_id="a"),
            Action(20.0, "goal", ge.GoalSpec(5.0, 5.0, 0.5, 1e6), goal_id="b")]
    run = simulate(acts, 120.0)
    names = [(e.goal_id, e.name) for e in run.events]
    assert names == [("a", "accepted"), ("a", "preempted"), ("b", "accepted"),
                     ("b", "arrived"), ("b", "succeeded")]
    b = run.results["b"]
    assert b.success and b.arrival_t_s == pytest.approx(b.start_t_s + b.arrival_time_s)
    # it brakes as hard as the pump allows, not carried on towards 30 m
    assert np.max(run.depth_m[run.t_s > 20.0]) <= _min_stop(profile, *_truth(run, 20.0)) + 1.0
    assert b.energy_eq19_j > 0.0 and b.energy_eq20_j > 0.0


def test_targets_below_the_rated_depth_margin_are_clipped_and_said(profile):
    loop = DepthLoop(profile)
    assert loop.start_goal("g", ge.GoalSpec(60.0)) == ""
    ev = loop.pop_events()[0]
    assert ev.target_depth_m == pytest.approx(60.0 - loop.controller.cfg.rated_margin_m)
    assert "clipped" in ev.message
    assert "outside" in loop.check_goal(ge.GoalSpec(61.0))


def test_goal_before_the_first_sample_starts_its_clock_then(profile):
    loop = DepthLoop(profile)
    loop.start_goal("g", ge.GoalSpec(10.0))
    loop.on_depth(5.0, -19.9, 1e-3)                  # refused: the clock waits
    cmd = loop.on_depth(5.1, 0.0, 1e-3)
    assert cmd.mode == CMD_RATE and loop.goal.tracker.start_t_s == pytest.approx(5.1)


# -- safety: the heaviness cap, the hold margin, the published margin ---------------------
def test_heaviness_cap_keeps_an_emergency_drain_above_the_rated_depth(profile):
    """At every depth, a vehicle at the cap, sinking at its terminal velocity, whose drain
    starts 2 s late (the watchdog), stops above the rated depth (vbs_sim.no_return's drain
    model, independent of the cap's table). The issue's figures: ~+2.3 kg at 30 m, +1.5 at
    40 m, +0.6 at 50 m, +0.3 at 55 m."""
    cap = heaviness_cap(profile)
    drain = DrainModel.from_profile(profile)
    depths = np.arange(0.0, 59.6, 0.5)
    caps = np.array([cap.cap_at(z) for z in depths])
    stops = drain.stop_depths_m(depths, caps, delay_s=2.0)
    assert np.all(stops <= profile.limits.rated_depth_m + 1e-6)
    assert 1.8 < cap.cap_at(30.0) <= 2.4 and 1.0 < cap.cap_at(40.0) <= 1.5
    assert 0.4 < cap.cap_at(50.0) <= 0.7 and 0.15 < cap.cap_at(55.0) <= 0.4


def test_deepest_hold_leaves_the_hold_room_to_be_stopped(profile):
    """The deepest setpoint (rated - rated_margin_m) with the hold's largest planned dB,
    drained 2 s late from its terminal velocity, stops above the rated depth."""
    loop = DepthLoop(profile)
    deepest = loop.controller.setpoint_limits_m()[1]
    hold_b = loop.cap.cap_at(deepest)
    stop = DrainModel.from_profile(profile).stop_depths_m(deepest, hold_b, delay_s=2.0)
    assert float(stop) <= profile.limits.rated_depth_m
    assert hold_b > loop.controller.hold.cfg.step_resolution_kg * 5


def test_dive_to_the_deepest_hold_never_passes_the_rated_depth_and_publishes_margin():
    run = simulate([Action(0.0, "goal", ge.GoalSpec(60.0, 1e6, 0.5, 1e6), goal_id="a")],
                   300.0)
    assert np.max(run.depth_m) < 60.0
    assert run.results["a"].arrival_time_s < 160.0


def test_no_return_margin_is_inf_when_light_and_finite_when_heavy(profile):
    loop = DepthLoop(profile)
    loop.on_depth(0.0, 30.0, 1e-3)
    assert loop.no_return() == (math.inf, math.inf)
    loop.estimator.x[2] += 0.8                      # 0.8 kg heavy at 30 m
    depth, margin = loop.no_return()
    assert 30.0 < depth < 80.0 and margin == pytest.approx(depth - loop.estimator.state.depth_m)


def test_leak_is_a_warning_once_the_bias_drifts_heavy(profile):
    loop = DepthLoop(profile)
    loop.on_depth(0.0, 20.0, 1e-3)
    for i in range(1, 200):
        loop.estimator.x[3] = 0.002 * i            # the bias creeps heavy, 2 g/s
        loop.on_depth(i * 1.0, 20.0, 1e-3)
    assert "leak" in loop.leak_warning


# -- energy ------------------------------------------------------------------------------
def test_eq19_with_the_real_pump_exceeds_the_ideal_and_eq20_matches_the_paper(profile):
    le = LegEnergy.from_profile(profile)
    ideal = le.eq19_ideal_j(0.0, 60.0, 1.0)
    assert ideal == pytest.approx(1.0 * 9.81 * 60.0, rel=1e-3)
    assert le.eq19_pump_j(0.0, 60.0, 1.0) > ideal / profile.pump.hydraulic_efficiency
    # eq. 20 at the terminal velocity of 2 kg over 60 m (the paper's Fig. 9 case)
    w = math.sqrt(2.0 * 9.81 / (0.5 * 0.8 * 1025.0 * 0.098))
    assert le.eq20_j(60.0, w) == pytest.approx(
        0.5 * 1025 * w * w * 0.8 * 0.098 * 60 / 0.8 + 40.0, rel=1e-3)


def test_economy_goal_spends_less_than_a_fast_one_and_arrives_later():
    fast = run_scenario(Scenario("f", 0.0, 30.0, hold_s=30.0,
                                 energy_mode=ge.ENERGY_MODE_FAST))
    eco = run_scenario(Scenario("e", 0.0, 30.0, hold_s=30.0,
                                energy_mode=ge.ENERGY_MODE_ECONOMY), duration_s=260.0)
    f, e = fast.results["goal"], eco.results["goal"]
    assert e.arrival_time_s > 1.5 * f.arrival_time_s
    assert e.pump_energy_j < 0.4 * f.pump_energy_j
    assert e.pump_energy_j <= 1.5 * e.energy_eq19_j


def test_economy_coasts_with_closed_valves_between_the_start_and_the_brake():
    """Economy: the cruise rides the dB filled at the start; every correction at depth would
    be a pump run (and in the graph a fill past neutral a pump proof)."""
    run = run_scenario(Scenario("e", 0.0, 30.0, hold_s=30.0,
                                energy_mode=ge.ENERGY_MODE_ECONOMY),
                       controller_overrides={"economy_speed_mps": 0.1}, duration_s=400.0)
    res = run.results["goal"]
    cruise = (run.depth_m > 3.0) & (run.depth_m < 25.0)
    moving = (run.fill_valve[cruise] > 0) | (run.drain_valve[cruise] > 0) \
        | (run.pump_power_w[cruise] > 0)
    print(f"economy 0.1 m/s: arrival {res.arrival_time_s:.1f} s, {res.pump_energy_j:.1f} J, "
          f"eq. 19 {res.energy_eq19_j:.1f} J, valves or pump on {moving.sum()} frames in cruise")
    assert cruise.sum() > 1000 and not moving.any()
    assert res.pump_energy_j <= 1.5 * res.energy_eq19_j
    assert abs(np.max(run.depth_m) - 30.0) < 0.5



def test_brake_step_lightness_stops_the_vehicle_at_its_distance(model):
    """vbs_control.brake_step against eq. 17 integrated (model.acceleration_mps2): a step
    leaving the vehicle eps light stops it from w_0 within D = (m+m_a)/2k ln(1 + k w_0^2/g eps)
    (1 %: the Euler step of 10 ms); at every speed the same D for the same fraction of drag."""
    d = brake_step.stop_distance_m(model, 0.5)
    for w0 in (0.045, 0.1):
        eps = brake_step.lightness_to_stop_kg(model, w0, d)
        assert eps == pytest.approx(0.5 * model.buoyancy_for_velocity_kg(w0), rel=1e-9)
        z, w, dt = 0.0, w0, 0.01
        while w > 0.0:
            w += model.acceleration_mps2(w, -eps) * dt
            z += w * dt
        assert z == pytest.approx(d, rel=0.01)


def test_slow_economy_brakes_at_depth_with_one_mass_step():
    """Economy at 0.05 m/s cruises on ~8 g: its brake at depth is ONE timed drain (the
    driver's MODE_MASS_STEP) of the cruise's dB and half its drag (base.ECONOMY_STEP_LIGHTNESS),
    not rate pulses of the 9 V flow and their trims (which drained 16.5 g for 8.2 g at 60 m);
    it stops at the target without passing it and the hold moves the half back (the open
    fill valve). The window is the transit's below 55 m: the hold's own steps, ~30 s after
    the arrival, are not the brake."""
    run = run_scenario(Scenario("e", 50.0, 59.5, hold_s=0.0,
                                energy_mode=ge.ENERGY_MODE_ECONOMY),
                       controller_overrides={"economy_speed_mps": 0.05}, duration_s=400.0)
    res = run.results["goal"]
    t_arr = res.arrival_time_s
    window = (run.depth_m > 55.0) & (run.t_s < t_arr + 30.0)
    brake = window & np.array([p == "transit" for p in run.phase])
    drains = np.diff(np.r_[0.0, run.drain_valve[brake]]) > 0      # drain valve openings
    water = run.water_mass_kg[brake]
    cruise_db = run.net_buoyancy_kg[np.argmax(run.depth_m > 55.0)]
    print(f"brake: {drains.sum()} drain(s), {1e3 * (water.max() - water.min()):.1f} g for a "
          f"cruise of {1e3 * cruise_db:.1f} g; arrival {t_arr:.1f} s, deepest "
          f"{run.depth_m[window].max():.2f} m")
    assert drains.sum() == 1
    assert water.max() - water.min() < 1.6 * cruise_db       # 1.5 + the flow's rounding
    assert run.depth_m[window].max() < 59.5 + 0.1   # the hold's band (hold.band_m)


def test_slow_economy_starts_with_one_mass_step_to_the_cruise_db(model):
    """Economy at 0.05 m/s rides ~10 g: its start is ONE timed fill (MODE_MASS_STEP) to the
    cruise's dB, k v^2 / g (eq. 17 at rest), then closed valves, not rate trims of the 9 V
    flow (which ran the pump five times near the surface, +21 / -8 / +13.5 / -8.5 / +13.5 g,
    and cruised on 13.5 g at 57 mm/s, whose brake at 59 m then drained 19 g). The step goes
    past neutral, so the driver's drain-path proof runs first (one drain pulse) and the step
    rides in its refill pulse, which puts the proof's water back as the flow count saw it:
    within a flow pulse (vbs_drivers.pump_proof), half of one on average."""
    run = run_scenario(Scenario("e", 0.0, 30.0, hold_s=0.0,
                                energy_mode=ge.ENERGY_MODE_ECONOMY),
                       controller_overrides={"economy_speed_mps": 0.05}, duration_s=90.0)
    fills = np.flatnonzero(np.diff(np.r_[0, (run.fill_valve > 0).astype(int)]) > 0)
    drains = np.flatnonzero(np.diff(np.r_[0, (run.drain_valve > 0).astype(int)]) > 0)
    pump_on = run.pump_power_w > 0
    cruise_db = model.buoyancy_for_velocity_kg(0.05)
    w_end = (run.depth_m[-1] - run.depth_m[-101]) / (run.t_s[-1] - run.t_s[-101])
    print(f"start: {fills.size} fill and {drains.size} drain opening(s), dB "
          f"{1e3 * run.net_buoyancy_kg[-1]:.1f} g (eq. 17: {1e3 * cruise_db:.1f} g), "
          f"{1e3 * w_end:.1f} mm/s at 80-90 s")
    assert fills.size == 1                                   # one timed fill: the step
    assert drains.size <= 1 and (drains.size == 0 or drains[0] < fills[0])   # the proof
    after = np.arange(pump_on.size) > fills[0] + np.argmin(run.fill_valve[fills[0]:] > 0)
    assert not (pump_on | (run.fill_valve > 0) | (run.drain_valve > 0))[after].any(), \
        "a rate trim after the step"
    # 10 % (1 g): the step is sized from the estimate's dB at rest (measured 10.22 g true
    # without the proof), + one flow pulse: the proof's refill (8.9 g true, measured)
    assert abs(run.net_buoyancy_kg[-1] - cruise_db) <= 0.1 * cruise_db + model.flow_pulse_mass_kg
    # and it cruises at that dB's terminal speed (eq. 17), valves closed
    assert w_end == pytest.approx(model.terminal_velocity_mps(run.net_buoyancy_kg[-1]),
                                  rel=0.05)


# -- respawn -----------------------------------------------------------------------------
def test_respawned_loop_resumes_the_goal_setpoint_from_its_state_file(profile, tmp_path):
    path = tmp_path / "controller_state.json"
    first = DepthLoop(profile, state_file=str(path))
    first.on_depth(0.0, 0.0, 1e-3)
    first.start_goal("g1", ge.GoalSpec(25.0))
    first.on_depth(0.1, 0.0, 1e-3)
    saved = json.loads(path.read_text())
    assert saved["mode"] == MODE_DEPTH and saved["goal_id"] == "g1"
    second = DepthLoop(profile, state_file=str(path))
    second.on_depth(50.0, 12.0, 1e-3)
    assert second.mode == MODE_DEPTH and second.setpoint_m == pytest.approx(25.0)
    events = second.pop_events()
    assert events[0].goal_id == "g1" and events[0].event == ge.EVENT_ABORTED


def test_respawned_loop_without_a_state_holds_the_depth_it_finds(profile, tmp_path):
    loop = DepthLoop(profile, state_file=str(tmp_path / "missing.json"))
    loop.on_depth(0.0, 33.0, 1e-3)
    assert loop.mode == MODE_DEPTH and loop.setpoint_m == pytest.approx(33.0)
    fresh = DepthLoop(profile, state_file=str(tmp_path / "missing2.json"))
    fresh.on_depth(0.0, -0.05, 1e-3)                 # at the surface: stays idle
    assert fresh.mode == MODE_IDLE


@pytest.mark.parametrize("latency_s", [0.0, 0.1])
def test_a_lagging_flow_count_is_compared_with_the_water_it_shows(profile, latency_s):
    """count_latency_s: in a pump drain at 30 m the flow count lags the plant's water by
    0.1 s (HIL with 10 Hz co-simulation ticks measured 0.114 s; 50 Hz ticks 0.04 s). Told
    the lag, the loop compares the count with its water 0.1 s before the count's stamp
    and follows the plant's water; not told, it is pulled a lag's flow high (more water than
    there is, a drain seen late: the buoyancy bias then took it in, HIL s21_hil1)."""
    lag_s, dt = 0.1, 0.1
    loop = DepthLoop(profile, config=LoopConfig(count_latency_s=latency_s))
    plant = Plant(profile, initial_depth_m=30.0, seed=3)
    drain = ActuatorCommand(12.0, -1, False, True)
    t, history = 0.0, [(0.0, plant.state.water_mass_kg)]
    errors = []
    for _ in range(120):
        loop.on_depth(t, plant.state.depth_m, 4e-4)
        loop.on_actuators(0.0, applied=(12.0, -1, False, True), stamp_s=t)
        ts, ws = zip(*history, strict=True)
        loop.on_tank(float(np.interp(t - lag_s, ts, ws)), 1e-8, stamp_s=t)
        errors.append(loop.estimator.state.water_mass_kg - plant.state.water_mass_kg)
        plant.step(dt, drain)
        t += dt
        history.append((t, plant.state.water_mass_kg))
    rate = (history[-1][1] - history[-41][1]) / 4.0        # [kg/s] the drain, < 0
    late = np.array(errors[-40:])
    print(f"latency {latency_s} s: drain {rate * 1e3:.1f} g/s, water error over the last 4 s "
          f"{late.mean() * 1e3:+.2f} g (the lag's flow {-rate * lag_s * 1e3:.2f} g)")
    if latency_s == lag_s:
        assert abs(late.mean()) < 0.15 * -rate * lag_s
    else:
        assert late.mean() == pytest.approx(-rate * lag_s, rel=0.3)


@pytest.mark.parametrize("seed", [2, 6])
def test_a_goal_right_after_a_start_at_depth_waits_for_the_estimate(model, seed):
    """A controller started (or respawned) at 10 m with the vehicle at rest, given a 30 m goal
    at once: its filter starts from the 0.5 kg bias prior and fuses its first seconds of
    depth noise into +-0.2 kg of dB estimate (controllers/base.py). The transit moves no
    ballast until the dB estimate's standard deviation is below ``start_max_sd_kg`` (~3 s),
    then dives as from a learnt vehicle. Without the wait these two seeds overshot 30 m by
    4.0 and 1.4 m (the driver's drain-path proof holding the dive's first fill ~1 s while the
    estimate swung), 1.9 and 0.7 m on the real DriverCore (tests/driver_rig.py)."""
    run = run_scenario(Scenario("fresh", 10.0, 30.0, hold_s=30.0, seed=seed), "cascaded_pid")
    b = min_time_between_depths(model, 10.0, 30.0)
    entry = float(b.t_s[np.argmax(np.abs(b.depth_m - 30.0) <= 0.5)])
    moved = (run.fill_valve > 0) | (run.drain_valve > 0)
    first_s = float(run.t_s[np.argmax(moved)])
    m = run.metrics
    print(f"seed {seed}: first valve at {first_s:.1f} s, arrival {m.arrival_time_s:.1f} s "
          f"({m.arrival_time_s / entry:.2f} x the bound), overshoot {m.overshoot_m:.3f} m")
    assert first_s >= 1.0, "the transit did not wait for the estimate"
    assert m.overshoot_m < 0.5
    assert m.arrival_time_s <= 1.25 * entry


def test_the_closed_loop_runs_the_drivers_drain_proof_before_a_fill_past_neutral(model):
    """vbs_bringup.closed_loop puts the driver's drain-path proof in front of its allocator
    (vbs_drivers.pump_proof, as the driver core does): a dive from the surface, neutral,
    fills past neutral with no drain in the last 10 s, so the drain valve opens first for
    the proof's pulse (8 flow pulses beyond the passive flow: >= 18 g out), then the fill."""
    run = run_scenario(Scenario("proof", 0.0, 10.0, hold_s=0.0), "cascaded_pid",
                       duration_s=6.0)
    fill, drain = run.fill_valve > 0, run.drain_valve > 0
    i_fill, i_drain = int(np.argmax(fill)), int(np.argmax(drain))
    assert drain.any() and fill.any() and i_drain < i_fill
    drained = run.water_mass_kg[0] - np.min(run.water_mass_kg[:i_fill + 1])
    print(f"proof: drain at {run.t_s[i_drain]:.1f} s, {1e3 * drained:.1f} g out, fill at "
          f"{run.t_s[i_fill]:.1f} s")
    assert drained >= 8 * model.flow_pulse_mass_kg
    assert not drain[i_fill:].any()            # one proof, then the dive's fill


def test_the_estimator_learns_a_drag_error_instead_of_a_bias():
    """The controller's model with 0.8 x the true drag coefficient (the scenario table's
    "drag -20 %"), 0 -> 30 m: the EKF's drag state (estimator.py, epsilon) takes the
    difference, +0.25 (1 / 0.8 - 1), so the buoyancy bias stays near zero at cruise and the
    dB estimate is the tank's: without it the bias read -0.3 to -0.44 kg at 0.65-0.77 m/s
    and dB was that much lighter than the water made the vehicle."""
    runs = {sd: run_scenario(Scenario("drag", 0.0, 30.0, hold_s=0.0, drag_scale=0.8),
                             "cascaded_pid", duration_s=45.0,
                             estimator_overrides={"drag_error_sd": sd})
            for sd in (0.0, 0.2)}
    fast = runs[0.2].true_velocity_mps > 0.6
    assert fast.any()
    err = {sd: np.max(np.abs(r.est_net_buoyancy_kg - r.net_buoyancy_kg)[fast])
           for sd, r in runs.items()}
    print(f"dB error at > 0.6 m/s: without the drag state {err[0.0]:.3f} kg, with "
          f"{err[0.2]:.3f} kg")
    assert err[0.0] > 0.2                     # the old filter's bias took the drag error
    assert err[0.2] < 0.03


def test_a_drag_error_does_not_cost_the_drop_weight_on_a_60_m_dive():
    """On the real DriverCore (tests/driver_rig.py): a 0 -> 60 m dive by a controller whose
    model has 0.8 x the true drag. Before the drag state and the hard heaviness cap (the
    controller drains whenever its dB exceeds the no-return cap of the present depth,
    controllers/base.py) the vehicle went on 2.45 kg heavy at 0.77 m/s past 30 m and the
    driver released the drop weight at 33.5-34.6 m (no-return margin gone; two seeds):
    safe, but the mission lost. Now it arrives, never past the rated depth."""
    rig = Rig(0.0, None, {"initial_water_at": "driver_start"}, 27)
    ctl = LoopController()
    ctl.loop = DepthLoop(PROFILE, "cascaded_pid",
                         model=VehicleModel.from_profile(PROFILE, drag_scale=0.8))
    ctl.goal(60.0)
    deepest = 0.0
    for _ in range(int(150.0 / FRAME_S)):
        rig.step(controller=ctl)
        deepest = max(deepest, rig.plant.state.depth_m)
    print(f"deepest {deepest:.2f} m, drop weight {rig.plant.drop_weight_released}, "
          f"final {rig.plant.state.depth_m:.2f} m")
    assert not rig.plant.drop_weight_released, rig.core.drop_weight.reason
    assert deepest < PROFILE.limits.rated_depth_m
    assert abs(rig.plant.state.depth_m - 59.5) < 0.5
    # what /diagnostics publishes: the learnt drag (1 / 0.8) and the one planned with
    est = ctl.loop.estimator.state
    assert est.drag_scale == pytest.approx(1.25, abs=0.03) and est.drag_scale_sd < 0.02
    assert ctl.loop.controller.drag_scale == pytest.approx(est.drag_scale, abs=0.03)


@pytest.mark.parametrize("strategy", ["cascaded_pid", "sliding_mode"])
def test_a_density_step_mid_descent_does_not_carry_the_vehicle_past_the_goal(strategy):
    """15 -> 35 m with the sea 10 kg/m^3 denser from 6 s into the goal (the Monte Carlo's
    mission 30: ~0.37 kg more buoyancy than the estimate knew, then a bias that catches up
    over ~20 s). sliding_mode chased its reference from behind, filled on to 2.1 kg at 0.7
    m/s a few metres short and went on to 50-54 m; now the transit brakes once the speed
    needs the braking curve's whole distance (controllers/base.py)."""
    scn = Scenario("density", 15.0, 35.0, density_change_kgpm3=10.0,
                   density_change_time_s=6.0, seed=1, hold_s=30.0)
    run = run_scenario(scn, strategy)
    overshoot = float(np.max(run.depth_m) - 35.0)
    print(f"{strategy}: overshoot {overshoot:.2f} m, arrival {run.metrics.arrival_time_s:.1f} s")
    assert overshoot < 0.5                  # the overshoot bound
    assert abs(run.depth_m[-1] - 35.0) < 0.5
