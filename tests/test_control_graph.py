"""The depth controller used the way another AUV stack uses it (issue 11): the real graph
(recorder, plant, driver, depth_controller; lockstep sim time; no mission node) driven by a
separate rclpy node through GoToDepth, judged by the plant's true depth (plant/state):
- idle at the surface for 20 s, then a 10 m goal: arrival within 1.25 x the time-optimal
  bound's entry into the band, overshoot < 0.5 m;
- a 30 m goal canceled when the vehicle passes 15 m: it brakes and holds where it comes to
  rest. The shortest stop the hydraulics allow is far below the cancel depth at full speed
  (heavy by ~2 kg at 0.6 m/s, the drain needs ~25 s: ~6-12 m), so it is judged against that
  physical minimum (the plant replayed from its true state with the pump draining at full
  voltage): it stops within 1 m of it and holds there, never going on to 30 m;
- a goal preempted 3 s after it started by one in the other direction: the second arrives
  within 1.25 x the bound (shot from the true moving state at the preemption:
  bounds.min_time_between_depths with a start velocity and buoyancy), overshoot < 0.5 m;
- with the stopping-distance envelope at 3 m (a second, smaller graph: plant, driver,
  depth_controller with ``max_stop_distance_m:=3.0``; parameters are read-only, set at
  launch) the 10 m goal after a 20 s idle still arrives (typically 1.27 x the bound
  without the envelope; asserted 1.5 x) with overshoot < 0.5 m, and a 30 m goal canceled
  when the vehicle passes 16 m stops within 3 m of the depth at cancel (the issue's
  "cancel settling within 3 m") and holds there;
- every goal's GoalEvents on controller/goals, the GoToDepth result stamps;
- live versus bag: each goal's live result (arrival, overshoot, start stamp) agrees with the
  metrics vbs_bringup.analyze computes from the recorded bag (the live ones track the
  estimate, the bag's the true depth: 1.5 s / 0.15 m, about the ADC truncation's 0.07 m
  offset at the descent speed plus one 0.1 s sample and the goal handshake).
"""
from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
import pytest
from vbs_bringup.bag.analysis import leg_table, load_run
from vbs_control.bounds import min_time_between_depths
from vbs_control.model import VehicleModel
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile

from vbs_sim import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = topics.DEFAULT_NAMESPACE
RATIO_MAX = 1.25          # arrival / bound entry (issue 11)
OVERSHOOT_MAX_M = 0.5
STOP_TOLERANCE_M = 1.0    # beyond the physical minimum stop
# max_stop_distance_m of the envelope graph: 3 m plans for a brake 2 s late, so the issue's
# 3 m holds with the envelope's own guarantee (the cancel stops ~2.3 m on); 3.5 m stops
# ~2.7 m on (1.19x instead of 1.27x for the 10 m goal), inside 3 m only by the delay's slack
ENVELOPE_M = 3.0
CANCEL_STOP_MAX_M = 3.0   # the "cancel settling within 3 m of the depth at cancel"
ENVELOPE_RATIO_MAX = 1.5  # the envelope graph's 10 m goal after an idle (see its test)
PROFILE = load_profile("standalone_vbs")


def _bound_entry_s(start_m: float, target_m: float, band_m: float = 0.5, velocity_mps=0.0,
                   buoyancy_kg=0.0) -> float:
    b = min_time_between_depths(VehicleModel.from_profile(PROFILE), start_m, target_m,
                                start_velocity_mps=velocity_mps, start_buoyancy_kg=buoyancy_kg)
    return float(b.t_s[np.argmax(np.abs(b.depth_m - target_m) <= band_m)])


def _min_stop_m(depth_m: float, velocity_mps: float, water_kg: float) -> float:
    """Deepest point when the pump drains at full voltage from this true state."""
    plant = Plant(PROFILE, initial_depth_m=depth_m, initial_water_mass_kg=water_kg, seed=0,
                  initial_heave_velocity_mps=velocity_mps)
    drain = ActuatorCommand(PROFILE.pump.max_voltage_v, -1, False, True)
    deepest = depth_m
    for _ in range(3000):
        s = plant.step(0.1, drain)
        deepest = max(deepest, s.depth_m)
        if s.heave_velocity_mps <= 0.0:
            break
    return deepest


class Client:
    """A separate rclpy node in sim time: GoToDepth client, truth and goal-event logs."""

    def __init__(self):
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.parameter import Parameter

        from vbs_interfaces.action import GoToDepth
        from vbs_interfaces.msg import GoalEvent, VehicleState

        self.GoToDepth = GoToDepth
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("goal_client", context=self.ctx, parameter_overrides=[
            Parameter("use_sim_time", value=True)])
        self.truth: list[tuple[float, float, float, float]] = []
        self.events: list = []
        self.node.create_subscription(VehicleState, f"{NS}/{topics.PLANT_STATE}",
                                      self._on_state, 100)
        self.node.create_subscription(GoalEvent, f"{NS}/{topics.CONTROLLER_GOALS}",
                                      self.events.append, 100)
        self.action = ActionClient(self.node, GoToDepth, f"{NS}/{topics.GO_TO_DEPTH}")
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_state(self, m):
        t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        water = m.total_mass_kg - PROFILE.hull.dry_mass_kg
        self.truth.append((t, m.depth_m, m.heave_velocity_mps, water))

    @property
    def now_s(self) -> float:
        return self.truth[-1][0] if self.truth else math.nan

    @staticmethod
    def wait(predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.02)
        return bool(predicate())

    def wait_sim(self, duration_s: float, timeout_s: float = 300.0) -> None:
        t_end = self.now_s + duration_s
        assert self.wait(lambda: self.now_s >= t_end, timeout_s), "sim time stalled"

    def send(self, target_m: float, hold_s: float = 5.0):
        goal = self.GoToDepth.Goal(target_depth_m=target_m, hold_time_s=hold_s,
                                   tolerance_m=0.5, timeout_s=600.0)
        future = self.action.send_goal_async(goal)
        assert self.wait(future.done, 30.0), "goal not answered"
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle, timeout_s: float = 300.0):
        future = handle.get_result_async()
        assert self.wait(future.done, timeout_s), "no result"
        return future.result().result

    def truth_after(self, t_s: float) -> np.ndarray:
        return np.array([row for row in self.truth if row[0] >= t_s])

    def close(self):
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=5.0)       # spin has returned: nothing uses the node now
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _true_arrival_and_overshoot(rows: np.ndarray, target_m: float) -> tuple[float, float]:
    t, z = rows[:, 0] - rows[0, 0], rows[:, 1]
    inside = np.abs(z - target_m) <= 0.5
    s = 1.0 if target_m >= z[0] else -1.0
    return float(t[np.argmax(inside)]) if inside.any() else math.inf, \
        float(max(0.0, np.max(s * (z - target_m))))


def _goal_rows(session, res) -> np.ndarray:
    """The true states from a goal's start to its end (the result's elapsed time)."""
    t0 = _stamp_s(res.start_stamp)
    return np.array([r for r in session["truth"] if t0 <= r[0] <= t0 + res.elapsed_s])


def _idle_goal_then_cancel(client, launcher, out: dict, cancel_at_m: float,
                           rest_s: float) -> None:
    """Idle 20 s at the surface, a 10 m goal (out["idle_goal"]), then a 30 m goal canceled
    when the true depth passes cancel_at_m (out["cancel_state"], out["cancel_result"]), and
    rest_s of simulated time to come to rest."""
    assert client.action.wait_for_server(timeout_sec=60.0), launcher.output()[-3000:]
    assert client.wait(lambda: client.truth, 60.0)
    client.wait_sim(20.0)                                       # idle at the surface
    out["idle_goal"] = client.result(client.send(10.0))
    h = client.send(30.0, hold_s=600.0)
    assert client.wait(lambda: client.truth[-1][1] >= cancel_at_m, 180.0)
    out["cancel_state"] = client.truth[-1]
    cancel = h.cancel_goal_async()
    assert client.wait(cancel.done, 30.0)
    out["cancel_result"] = client.result(h)
    client.wait_sim(rest_s)


@pytest.fixture(scope="module")
def graph_session(tmp_path_factory):
    from conftest import NodeProcess

    tmp = tmp_path_factory.mktemp("control_graph")
    launcher = NodeProcess([sys.executable, "-m", "vbs_bringup.launcher", "--nodes",
                            "recorder,plant,driver,depth_controller", "--sim-time",
                            "--runs-dir", str(tmp), "--run-name", "goals", "--no-summary"],
                           tmp / "launch.log")
    client = Client()
    out: dict = {"launcher": launcher}
    try:
        # 1. a goal after an idle at the surface, 2. cancel mid-travel
        _idle_goal_then_cancel(client, launcher, out, cancel_at_m=15.0, rest_s=100.0)
        # 3. preemption 3 s into a goal, in the other direction
        rest = client.truth[-1][1]
        first = client.send(rest + 10.0, hold_s=600.0)
        client.wait_sim(3.0)
        second = client.send(rest - 8.0)
        out["preempted"] = client.result(first)
        out["preempting"] = client.result(second)
        out["truth"] = list(client.truth)
        out["events"] = list(client.events)
    finally:
        client.close()
        out["code"] = launcher.stop(timeout_s=30.0)
    out["bag"] = tmp / "goals" / "bag"
    return out


@pytest.fixture(scope="module")
def envelope_session(tmp_path_factory):
    """The envelope graph: idle 20 s, a 10 m goal, then a 30 m goal canceled when the true
    depth passes 16 m (6 m into the travel: at the envelope's cruise speed)."""
    from conftest import NodeProcess

    tmp = tmp_path_factory.mktemp("control_graph_envelope")
    launcher = NodeProcess([sys.executable, "-m", "vbs_bringup.launcher", "--nodes",
                            "plant,driver,depth_controller", "--sim-time", "--runs-dir",
                            str(tmp), "--run-name", "envelope", "--no-summary", "-p",
                            f"depth_controller.max_stop_distance_m:={ENVELOPE_M}"],
                           tmp / "launch.log")
    client = Client()
    out: dict = {}
    try:
        _idle_goal_then_cancel(client, launcher, out, cancel_at_m=16.0, rest_s=60.0)
        out["truth"] = list(client.truth)
        out["events"] = list(client.events)
    finally:
        client.close()
        launcher.stop(timeout_s=30.0)
    return out


def _idle_goal_arrival(session) -> tuple[float, float, float]:
    """The session's 10 m goal after its 20 s idle: (true arrival [s], overshoot [m], the
    time-optimal bound [s]); the goal itself must have succeeded."""
    res = session["idle_goal"]
    assert res.success, res.message
    arrival, overshoot = _true_arrival_and_overshoot(_goal_rows(session, res), 10.0)
    return arrival, overshoot, _bound_entry_s(0.0, 10.0)


def test_goal_after_an_idle_at_the_surface_arrives_near_the_bound(graph_session):
    arrival, overshoot, bound = _idle_goal_arrival(graph_session)
    print(f"idle 20 s -> 10 m: true arrival {arrival:.1f} s (bound {bound:.1f} s, ratio "
          f"{arrival / bound:.2f}), overshoot {overshoot:.2f} m")
    assert arrival <= RATIO_MAX * bound, f"arrival {arrival:.1f} s vs bound {bound:.1f} s"
    assert overshoot < OVERSHOOT_MAX_M


def _cancel_taken(session: dict) -> tuple[float, np.ndarray, np.ndarray]:
    """The canceled goal's result checked; (the time the controller took the cancel, the
    true state then (t, depth, velocity, water), the true rows from then on). The stop is
    judged from the true state when the controller took the cancel (its CANCELED event's
    stamp): the time the request spends in DDS before that is the client's and the
    machine's (lockstep sim time runs on meanwhile), not the brake's."""
    from vbs_interfaces.msg import GoalEvent as E

    res = session["cancel_result"]
    assert not res.success and "canceled" in res.message
    canceled = [ev for ev in session["events"] if ev.event == E.EVENT_CANCELED]
    assert len(canceled) == 1, canceled
    t_c = _stamp_s(canceled[0].header.stamp)
    truth = np.array(session["truth"])
    return t_c, truth[int(np.argmin(np.abs(truth[:, 0] - t_c)))], truth[truth[:, 0] >= t_c]


def test_cancel_brakes_to_the_physical_minimum_and_holds(graph_session):
    t_sent = graph_session["cancel_state"][0]
    t_c, (_, z_c, w_c, water_c), rows = _cancel_taken(graph_session)
    print(f"cancel requested at {t_sent:.1f} s, taken at {t_c:.1f} s (sim)")
    rows = rows[rows[:, 0] <= t_c + 100.0]
    stop = _min_stop_m(z_c, w_c, water_c)
    deepest = float(np.max(rows[:, 1]))
    print(f"cancel at {z_c:.2f} m ({w_c:.2f} m/s): deepest {deepest:.2f} m, the pump's "
          f"shortest stop {stop:.2f} m, final {rows[-1, 1]:.2f} m")
    assert deepest <= stop + STOP_TOLERANCE_M, f"cancel at {z_c:.1f} m: deepest {deepest:.2f}" \
                                               f" m, the pump's shortest stop {stop:.2f} m"
    assert deepest < 30.0 - 2.0, "it went on towards the canceled target"
    tail = rows[rows[:, 0] >= t_c + 60.0, 1]
    assert np.max(tail) - np.min(tail) < 1.0, "not holding where it stopped"


def test_cancel_with_the_envelope_stops_within_it_and_holds(envelope_session):
    """Judged from the depth when the controller took the cancel (its CANCELED stamp, as
    above); the depth at the request is printed too."""
    t_c, (_, z_c, w_c, _), rows = _cancel_taken(envelope_session)
    deepest = float(np.max(rows[:, 1]))
    print(f"envelope {ENVELOPE_M} m: cancel requested at "
          f"{envelope_session['cancel_state'][1]:.2f} m, taken at {z_c:.2f} m ({w_c:.2f} m/s):"
          f" deepest {deepest:.2f} m, final {rows[-1, 1]:.2f} m")
    assert w_c > 0.2, "canceled at speed"
    assert deepest <= z_c + min(ENVELOPE_M, CANCEL_STOP_MAX_M), \
        f"cancel at {z_c:.2f} m: deepest {deepest:.2f} m"
    tail = rows[rows[:, 0] >= t_c + 40.0, 1]
    assert tail.size and np.max(tail) - np.min(tail) < 1.0, "not holding where it stopped"


def test_goal_after_an_idle_with_the_envelope(envelope_session):
    """The issue's goal after an idle with the envelope, against the bound WITHOUT it (what
    the pump allows). In process 1.20x at 3 m (bench_stop_envelope); the graph adds ~2 s,
    as without the envelope: 1.27x at 3 m here (3.5 m: 1.19-1.20x in 7 of 8 runs, 1.28x once
    with the 2 cores loaded 4.8). 1.25x is asserted without the envelope above and with it
    in process (test_stop_envelope); here ENVELOPE_RATIO_MAX, so that the check fails on a
    broken plan, not on a busy machine."""
    arrival, overshoot, bound = _idle_goal_arrival(envelope_session)
    print(f"envelope {ENVELOPE_M} m, idle 20 s -> 10 m: true arrival {arrival:.1f} s (bound "
          f"{bound:.1f} s, ratio {arrival / bound:.2f}), overshoot {overshoot:.2f} m")
    assert arrival <= ENVELOPE_RATIO_MAX * bound, f"arrival {arrival:.1f} s vs bound " \
                                                  f"{bound:.1f} s"
    assert overshoot < OVERSHOOT_MAX_M


def test_preempting_goal_in_the_other_direction(graph_session):
    pre, res = graph_session["preempted"], graph_session["preempting"]
    assert not pre.success and "preempted" in pre.message
    assert res.success, res.message
    rows = _goal_rows(graph_session, res)
    target = res.final_depth_m - res.final_error_m
    arrival, overshoot = _true_arrival_and_overshoot(rows, target)
    # from the true state when it started (moving and heavy: 3 s into the first goal)
    bound = _bound_entry_s(rows[0, 1], target, velocity_mps=rows[0, 2],
                           buoyancy_kg=rows[0, 3] - PROFILE.neutral_water_mass_kg)
    print(f"preempt {rows[0, 1]:.2f} m ({rows[0, 2]:.2f} m/s) -> {target:.2f} m: true arrival "
          f"{arrival:.1f} s (bound {bound:.1f} s, ratio {arrival / bound:.2f}), overshoot "
          f"{overshoot:.2f} m")
    assert arrival <= RATIO_MAX * bound, f"arrival {arrival:.1f} s vs bound {bound:.1f} s"
    assert overshoot < OVERSHOOT_MAX_M


def test_goal_events_and_result_stamps(graph_session):
    from vbs_interfaces.msg import GoalEvent as E

    by_goal: dict[str, list[int]] = {}
    for ev in graph_session["events"]:
        by_goal.setdefault(ev.goal_id, []).append(ev.event)
    sequences = list(by_goal.values())
    assert sequences == [
        [E.EVENT_ACCEPTED, E.EVENT_ARRIVED, E.EVENT_SUCCEEDED],
        [E.EVENT_ACCEPTED, E.EVENT_CANCELED],
        [E.EVENT_ACCEPTED, E.EVENT_PREEMPTED],
        [E.EVENT_ACCEPTED, E.EVENT_ARRIVED, E.EVENT_SUCCEEDED]], sequences
    for key in ("idle_goal", "preempting"):
        res = graph_session[key]
        start, arrival = _stamp_s(res.start_stamp), _stamp_s(res.arrival_stamp)
        assert start > 0.0 and arrival == pytest.approx(start + res.arrival_time_s, abs=1e-6)
        assert res.energy_eq19_j > 0.0 and res.energy_eq20_j > 0.0 and res.pump_energy_j > 0.0


def test_live_results_agree_with_the_recorded_bag(graph_session):
    assert graph_session["code"] in (0, 130, -2)
    run = load_run(graph_session["bag"])
    legs = leg_table(run)
    for key in ("idle_goal", "preempting"):
        res = graph_session[key]
        start = _stamp_s(res.start_stamp) - run.t0_s
        leg = legs.iloc[int(np.argmin(np.abs(legs["t_start_s"] - start)))]
        assert abs(leg["t_start_s"] - start) < 0.5
        assert leg["arrival_time_s"] == pytest.approx(res.arrival_time_s, abs=1.5)
        assert leg["overshoot_m"] == pytest.approx(res.overshoot_m, abs=0.15)
