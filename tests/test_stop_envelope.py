"""The stopping-distance envelope (the loop's ``max_stop_distance_m``; vbs_control.recovery
StopEnvelope): the planned |dB| is capped so that a full-rate brake started
``recovery_delay_s`` late stops within the distance of the present depth, descending
(drain) and ascending (fill); off by default, and then nothing changes."""
from __future__ import annotations

import numpy as np
import pytest
from vbs_bringup.closed_loop import Action, Scenario, simulate
from vbs_control.bounds import min_time_between_depths
from vbs_control.depth_loop import DepthLoop
from vbs_control.loop_config import LoopConfig
from vbs_control.model import VehicleModel
from vbs_control.recovery import stop_envelope
from vbs_control.reference import ReferenceTrajectory
from vbs_sim.no_return import DrainModel
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile

from vbs_control import goal_events as ge

DISTANCE_M = 3.0
DELAY_S = 2.0            # LoopConfig.recovery_delay_s's default


@pytest.fixture(scope="module")
def profile():
    return load_profile("standalone_vbs")


@pytest.fixture(scope="module")
def envelope(profile):
    return stop_envelope(profile, DISTANCE_M, delay_s=DELAY_S)


def test_off_by_default_builds_nothing_and_keeps_the_no_return_cap(profile):
    assert stop_envelope(profile, 0.0) is None
    loop = DepthLoop(profile)
    assert LoopConfig().max_stop_distance_m == 0.0 and loop.envelope is None
    assert loop.controller.light_cap is None and loop.controller.reference.light_cap is None
    assert loop.controller.heavy_cap == loop.cap.cap_at        # the no-return cap itself
    on = DepthLoop(profile, config=LoopConfig(max_stop_distance_m=DISTANCE_M))
    for z in (5.0, 30.0, 58.0):
        assert on.controller.heavy_cap(z) == min(on.cap.cap_at(z), on.envelope.heavy_at(z))
        assert on.controller.light_cap(z) == on.envelope.light_at(z)


def test_caps_are_finite_at_depth_and_unlimited_for_an_ascent_near_the_surface(envelope):
    """Heavy: a limit from the surface down (and tighter than the no-return cap). Light: no
    limit within the distance of the surface (the surface stops it), a limit below."""
    assert 0.2 < envelope.heavy_at(10.0) < 1.0 and 0.2 < envelope.light_at(10.0) < 1.0
    assert envelope.light_at(DISTANCE_M - 0.5) == np.inf
    assert np.isfinite(envelope.light_at(DISTANCE_M + 0.5))
    assert envelope.heavy_at(55.0) < envelope.heavy_at(5.0)   # the drain is slower deep


@pytest.mark.parametrize("direction", [1, -1])
def test_brake_from_the_capped_state_stops_within_the_distance_on_the_plant(
        profile, envelope, direction):
    """The worst case the cap admits (|dB| at the cap, moving at its terminal velocity), on
    the REAL plant (vbs_sim.Plant, not the envelope's drain model): the valves closed for
    the delay, then the pump at full voltage against the motion; the farthest point is
    within the distance of the depth the brake was asked at."""
    drain = DrainModel.from_profile(profile)
    depths = [6.0, 12.0, 20.0, 30.0, 45.0, 58.0] if direction > 0 else [6.0, 15.0, 30.0, 55.0]
    hold = ActuatorCommand()
    brake = ActuatorCommand(profile.pump.max_voltage_v, -direction, direction < 0,
                            direction > 0)
    for z0 in depths:
        cap = envelope.heavy_at(z0) if direction > 0 else envelope.light_at(z0)
        assert np.isfinite(cap) and cap > 0.05, (z0, cap)
        w0 = direction * float(drain.terminal_velocity_mps(cap))
        plant = Plant(profile, initial_depth_m=z0, seed=0, initial_heave_velocity_mps=w0,
                      initial_water_mass_kg=profile.neutral_water_mass_kg + direction * cap)
        far, t = z0, 0.0
        while t < 300.0:
            s = plant.step(0.1, hold if t < DELAY_S else brake)
            t += 0.1
            far = max(far, s.depth_m) if direction > 0 else min(far, s.depth_m)
            if t > DELAY_S and s.heave_velocity_mps * direction <= 0.0:
                break
        assert direction * (far - z0) <= DISTANCE_M, (z0, cap, far)
        assert direction * (far - z0) > 0.5 * DISTANCE_M, "the cap is needlessly tight"


@pytest.mark.parametrize("direction", [1, -1])
def test_planned_net_buoyancy_respects_the_envelope(profile, envelope, direction):
    """The reference (the plan the controller follows) for a 0 -> 40 m descent and a
    40 -> 0 m ascent: from every planned state (depth, velocity, dB) a brake started 2 s
    late stops within the distance (vbs_sim.no_return's model, from the planned velocity);
    |dB| is within one step of the envelope's excess grid (~6 %: the cap is a staircase in
    depth that the rate-limited plan follows) of the cap at its own depth, and the plan
    rides it (the envelope costs arrival time only as far as it must)."""
    ref = ReferenceTrajectory(VehicleModel.from_profile(profile))
    ref.heavy_cap, ref.light_cap = envelope.heavy_at, envelope.light_at
    cap = envelope.heavy_at if direction > 0 else envelope.light_at
    start, target = (0.0, 40.0) if direction > 0 else (40.0, 0.0)
    ref.reset(start)
    pts = np.array([(p.depth_m, p.velocity_mps, p.net_buoyancy_kg)
                    for p in (ref.step(0.1, target) for _ in range(3000))])
    z, w, b = pts.T
    assert abs(z[-1] - target) < 0.1, "the capped plan still arrives"
    moving = direction * w > 0.01
    excess = direction * b
    assert np.all(excess <= 1.07 * np.array([cap(x) for x in z]) + 1e-9)
    stops = DrainModel.from_profile(profile).stop_depths_m(
        z[moving], np.maximum(excess[moving], 0.0), velocity_mps=w[moving], delay_s=DELAY_S,
        direction=direction)
    assert np.all(direction * (stops - z[moving]) <= DISTANCE_M), np.max(
        direction * (stops - z[moving]))
    assert np.max(excess) > 0.9 * cap(20.0), "the plan rides the cap, not below it"


class _CancelAt:
    """closed_loop script: cancel the goal when the true depth passes ``depth_m``."""

    def __init__(self, depth_m: float, direction: int):
        self.depth_m, self.direction, self.t_c, self.done = depth_m, direction, None, False

    def poll(self, t_s, loop, state, events):
        if self.t_c is None and t_s > 1.0 and self.direction * (
                state.depth_m - self.depth_m) >= 0.0:
            self.t_c = t_s
            return [Action(t_s, "cancel")]
        if self.t_c is not None and t_s > self.t_c + 60.0:
            self.done = True
        return []


@pytest.mark.parametrize("start, target, cancel_m", [(0.0, 30.0, 13.0), (30.0, 0.0, 17.0)])
def test_cancel_mid_travel_stops_within_the_envelope_in_the_closed_loop(start, target,
                                                                        cancel_m):
    """The closed loop (real plant, driver conversion and allocator, EKF, DepthLoop) with
    the envelope at 3 m: a goal canceled mid-travel (descent and ascent) stops within 3 m
    of the depth at cancel and holds there (without the envelope: ~12 m, test_control_graph)."""
    direction = 1 if target > start else -1
    script = _CancelAt(cancel_m, direction)
    run = simulate([Action(1.0, "goal", ge.GoalSpec(target, 1e6, 0.5, 1e6), goal_id="g")],
                   400.0, Scenario("cancel", start, target), script=script,
                   loop_config=LoopConfig(max_stop_distance_m=DISTANCE_M))
    assert script.t_c is not None and "canceled" in run.results["g"].message
    ic = int(np.searchsorted(run.t_s, script.t_c))
    z_c = run.depth_m[ic]
    assert abs(run.true_velocity_mps[ic]) > 0.25, "canceled at speed"
    after = run.depth_m[ic:]
    far = np.max(after) if direction > 0 else np.min(after)
    assert direction * (far - z_c) <= DISTANCE_M, f"cancel at {z_c:.2f} m: went to {far:.2f} m"
    tail = run.depth_m[run.t_s >= run.t_s[-1] - 20.0]
    assert np.ptp(tail) < 0.5 and abs(tail[-1] - z_c) <= DISTANCE_M


ISSUE_ENVELOPE_M = 3.5    # meets both of the issue's numbers (below); 3 m: 1.27x


def test_goal_after_an_idle_meets_the_issue_with_the_envelope(profile):
    """The issue's scenario in process: idle 20 s at the surface, then a 10 m goal; with a
    3.5 m envelope the arrival is still within 1.25 x the bound WITHOUT the envelope (the
    bench's bound on the true plant), the overshoot < 0.5 m, and a goal canceled at full
    speed stops within the issue's 3 m. (The dive starts behind the driver's drain-path
    proof, ~1.4 s: with a 3 m envelope it arrives at 1.27x, as in the graph.)"""
    b = min_time_between_depths(VehicleModel.from_profile(profile), 0.0, 10.0)
    entry = float(b.t_s[np.argmax(np.abs(b.depth_m - 10.0) <= 0.5)])
    config = LoopConfig(max_stop_distance_m=ISSUE_ENVELOPE_M)
    run = simulate([Action(20.0, "goal", ge.GoalSpec(10.0, 1e6, 0.5, 1e6), goal_id="g")],
                   120.0, Scenario("idle", 0.0, 10.0), leg_start_s=20.0, loop_config=config)
    m = run.metrics
    assert m.arrival_time_s <= 1.25 * entry, (m.arrival_time_s, entry)
    assert m.overshoot_m < 0.5
    script = _CancelAt(13.0, 1)
    run = simulate([Action(1.0, "goal", ge.GoalSpec(30.0, 1e6, 0.5, 1e6), goal_id="g")],
                   200.0, Scenario("cancel", 0.0, 30.0), script=script, loop_config=config)
    ic = int(np.searchsorted(run.t_s, script.t_c))
    assert abs(run.true_velocity_mps[ic]) > 0.25, "canceled at speed"
    assert np.max(run.depth_m[ic:]) - run.depth_m[ic] <= 3.0
