"""The depth controller without ROS: estimator feeding, modes, GoToDepth goals (accept,
preempt, cancel, succeed, abort), the no-return cap, the leak warning, energy per leg and the
respawn state. The depth_controller node is a thin adapter over one ``DepthLoop``, and
``vbs_bringup.closed_loop`` (the bench) runs the same object, so a benchmark meets every
code path the graph does (the first sample, idles at the surface, goals at any time).

Per depth sample (``on_depth``): predict the estimator with the rate commanded over the last
period, fuse the reading, then in depth mode run the controller towards the setpoint and
track the active goal. Water mass (``on_tank``) and the driver's energy (``on_actuators``)
arrive in between.

Goals, preemption, cancel and idle (what the GoToDepth action promises):
- a goal may arrive at any time: before the first depth sample (its clock starts then), at
  the surface after any idle, mid-travel or during a hold of another goal. From idle the
  controller starts from the estimate; from depth mode it keeps its state (reference,
  integrators) and only the setpoint moves, so a preempting goal continues smoothly;
- the target is clipped to the setpoint limits: the surface and the rated depth less
  ``rated_margin_m`` (room for the hold's excursion; the sea floor less its margin); the
  goal then holds the clipped depth and its feedback/result message says so;
- a newer goal (or a ``depth_setpoint`` message) PREEMPTS the active goal (its result:
  not successful, "preempted"); an emergency surface ABORTS it;
- CANCEL brakes: the pump at its maximum rate against the motion (draining to stop a
  descent, filling to stop an ascent: the shortest stop the hydraulics allow) until the
  vehicle is slower than BRAKE_END_SPEED_MPS or neutral, phase "brake"; then the setpoint
  becomes the depth where braking on from there stops (``stopping_depth_m``, never beyond
  the canceled target) and the controller holds it; the vehicle never goes on to the old
  target. At rest, cancel holds the present depth;
- after success the goal's depth stays held (depth mode) until another command; IDLE (the
  set_mode service) closes the valves and holds the ballast: the vehicle drifts.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from . import goal_events as ge
from .controllers import make_controller
from .controllers.base import PHASE_HOLD, PHASE_SAFE, ControlOutput
from .estimator import DepthEstimator
from .goal_tracker import GoalTracker
from .leak import LeakWatch
from .leg_energy import LegEnergy
from .loop_config import LOOP_SPECS, LoopConfig
from .loop_state import STATE_PERIOD_S, LoopState, read_state, write_state
from .recovery import heaviness_cap, planning_caps, stop_envelope
from .step_ramp import CountGate, PulseReport, StepLedger

MODE_IDLE, MODE_DEPTH, MODE_EMERGENCY = 0, 1, 2      # vbs_interfaces/srv/SetMode MODE_*
MODE_NAMES = {MODE_IDLE: "idle", MODE_DEPTH: "depth", MODE_EMERGENCY: "emergency_surface"}
# vbs_interfaces/msg/BallastCommand MODE_*
CMD_IDLE, CMD_RATE, CMD_EMERGENCY, CMD_MASS_STEP = 0, 1, 3, 4
PHASE_IDLE, PHASE_BRAKE = "idle", "brake"
ESTIMATOR_PREFIX = "estimator."
MAX_COUNT_LEAD_S = 1.0              # [s] the most a tank count leads the estimate by
BRAKE_END_SPEED_MPS = 0.05          # [m/s] a cancel's full-rate brake ends below this speed


@dataclass(frozen=True)
class LoopCommand:
    """What to send the driver (vbs_interfaces/msg/BallastCommand)."""

    mode: int
    rate_kg_s: float = 0.0
    mass_step_kg: float = 0.0
    step_id: int = 0


class DepthLoop:
    """One vehicle's depth controller (see the module docstring)."""

    def __init__(self, profile, strategy: str = "cascaded_pid", *,
                 control: Mapping[str, Any] | None = None,
                 estimator: Mapping[str, Any] | None = None,
                 config: LoopConfig | None = None, model=None,
                 state_file: str | None = None, heavy_cap: bool = True):
        self.profile = profile
        self.strategy = strategy
        self.cfg = config or LoopConfig()
        self.controller = make_controller(strategy, profile, model=model, **dict(control or {}))
        self.model = self.controller.model
        self.estimator = DepthEstimator(model=self.model, **dict(estimator or {}))
        self.cap = heaviness_cap(profile, delay_s=self.cfg.recovery_delay_s) if heavy_cap else None
        self.envelope = stop_envelope(profile, self.cfg.max_stop_distance_m,
                                      delay_s=self.cfg.recovery_delay_s)   # None: off
        self.controller.set_caps(*planning_caps(self.cap, self.envelope))
        self.controller.set_mass_steps(self.cfg.hold_mass_steps)
        self.steps, self._period_s = StepLedger(), 0.1   # steps sent/reported; [s] period
        self.count_gate = CountGate()
        self.energy = LegEnergy.from_profile(profile, self.model)
        self.rated_depth_m = float(self.model.rated_depth_m)
        self.mode = MODE_IDLE
        self.setpoint_m = 0.0
        self.braking, self._brake_dir = False, 0   # _brake_dir +1/-1: braking a descent/ascent
        self.last_t_s: float | None = None
        self.last_rate_kg_s = 0.0
        self.pump_energy_j = 0.0
        self.applied: tuple | None = None   # (voltage, direction, fill, drain) applied
        self.last_output: ControlOutput | None = None
        self.goal: ge.ActiveGoal | None = None
        self.results: dict[str, ge.GoalResult] = {}
        self._events: list[ge.GoalEvent] = []
        self._reset_pending = False
        self._economy_default = self.cfg.energy_mode == "economy"
        self.controller.set_energy_mode(self._economy_default)
        self.leak = LeakWatch(self.cfg.leak_window_s)
        self.state_file = state_file or None
        self._last_state_s = -math.inf
        self._restored = read_state(self.state_file) if self.state_file else None
        self._fresh_start = self.state_file is not None

    @classmethod
    def from_parameters(cls, profile, values: Mapping[str, Any], **kwargs) -> DepthLoop:
        """From the node's flat parameters (nodes/depth_controller_params): the loop's
        own, ``estimator.*`` and the controller's (everything else but profile/strategy)."""
        own = {s.name for s in LOOP_SPECS}
        skip = {"profile", "strategy", "state_file", "diagnostics_period_s"}
        return cls(profile, values.get("strategy", "cascaded_pid"),
                   control={k: v for k, v in values.items() if k not in own | skip
                            and not k.startswith(ESTIMATOR_PREFIX)},
                   estimator={k.removeprefix(ESTIMATOR_PREFIX): v for k, v in values.items()
                              if k.startswith(ESTIMATOR_PREFIX)},
                   config=LoopConfig(**{k: v for k, v in values.items() if k in own}),
                   state_file=values.get("state_file") or None, **kwargs)

    # --- sensor path ----------------------------------------------------------------------
    def on_depth(self, t_s: float, depth_m: float, variance_m2: float) -> LoopCommand:
        """One control step per depth sample (+ down, its variance): the command to send."""
        self._fuse_counts(self.count_gate.flush())   # its actuator state never came
        if self.last_t_s is not None and t_s > self.last_t_s:
            rate = self._flow_rate_kgps()          # the flow over the last period
            self._period_s = t_s - self.last_t_s
            self.estimator.predict(self._period_s, rate, self.steps.ramp.due_kg(t_s))
            self.controller.applied_rate_kgps = None if self.applied is None else rate
        self.last_t_s = t_s
        started = self.estimator.started
        self.estimator.update_depth(depth_m, max(variance_m2, 1e-6))
        est = self.estimator.state
        if self.estimator.started and not started:
            self._on_first_sample(t_s, est)
        if self._reset_pending and self.estimator.started:
            self._reset_controller(est)
        out = None
        command = self._brake(est) if self._brake_dir and self.mode == MODE_DEPTH else None
        if command is not None:
            pass                                 # a cancel's brake (``_brake``)
        elif self.mode == MODE_DEPTH and self.estimator.started:
            out = self.controller.update(t_s, est, self.setpoint_m)
            if self.braking and out.phase == PHASE_HOLD:
                self.braking = False
            if out.phase == PHASE_SAFE:
                command = LoopCommand(CMD_EMERGENCY)
            elif self.controller.mass_steps and (out.phase == PHASE_HOLD
                                                 or self.controller.economy_stepped):
                if out.mass_step_kg:
                    self.steps.send(out.mass_step_kg)
                elif (held := self.steps.held_back(t_s)) is not None:   # behind a proof
                    self.steps.amend(self.controller.amend_step_kg(est, *held))
                # repeated between steps: the driver holds the ballast (valves closed)
                command = LoopCommand(CMD_MASS_STEP, 0.0, self.steps.mass_kg,
                                      self.steps.step_id)
            else:
                command = LoopCommand(CMD_RATE, float(out.rate_kg_s))
        elif self.mode == MODE_EMERGENCY:
            command = LoopCommand(CMD_EMERGENCY)
        else:
            command = LoopCommand(CMD_IDLE)
        self.last_rate_kg_s, self.last_output = command.rate_kg_s, out
        self._track_goal(t_s, est)
        self._watch_leak(t_s, est)
        if self.state_file and t_s - self._last_state_s >= STATE_PERIOD_S:
            self._save_state()
        return command

    def on_tank(self, water_mass_kg: float, variance_kg2: float,
                stamp_s: float | None = None) -> None:
        """The flow count's water [kg] and variance [kg^2] at ``stamp_s`` (None: now), fused
        after the same frame's actuator state (step_ramp.CountGate); a count stamped after
        the last depth sample is compared with the flow until then."""
        self._fuse_counts(self.count_gate.count(water_mass_kg, variance_kg2, stamp_s))

    def _fuse_counts(self, counts: list) -> None:
        for water_mass_kg, variance_kg2, stamp_s in counts:
            t0, lag = self.last_t_s, self.cfg.count_latency_s   # it shows the water lag early
            lead_s = 0.0 if t0 is None else min(max((t0 if stamp_s is None else stamp_s) - t0,
                                                    0.0), MAX_COUNT_LEAD_S) - lag
            ahead_kg = lead_s * self._flow_rate_kgps() + (self.steps.ramp.between_kg(
                t0, t0 + lead_s) if lead_s else 0.0)   # the flow, and a pulse's, until then
            self.estimator.update_water_mass(water_mass_kg, max(variance_kg2, 1e-8), ahead_kg)

    def on_actuators(self, pump_energy_j: float, applied: tuple | None = None,
                     last_step_id: int | None = None, pulse: PulseReport | None = None,
                     stamp_s: float | None = None) -> None:
        """The driver's ActuatorState at ``stamp_s`` (None: now): its pump energy estimate
        [J], what it applies (pump voltage [V], direction, fill open, drain open), the last
        mass step it carried out (our steps are numbered on from it) and its last timed
        pulse (its water added to the tank's once, as it flows: vbs_control.step_ramp)."""
        self.pump_energy_j = float(pump_energy_j)
        if applied is not None:
            self.applied = applied
        if last_step_id is not None:
            self.steps.driver_step(last_step_id)
        if pulse is not None:
            self.estimator.add_water_step(self.steps.pulse(
                pulse, self.controller.hold.cfg.step_latency_s, self.last_t_s or 0.0))
        self._fuse_counts(self.count_gate.actuators(stamp_s))

    def _flow_rate_kgps(self) -> float:
        """The flow now: what the driver applies (valve before pump, deadband), else asked."""
        if self.applied is None:
            return self.last_rate_kg_s
        est, (voltage, direction, fill_open, drain_open) = self.estimator.state, self.applied
        return self.model.applied_rate_kgps(voltage, direction, fill_open, drain_open,
                                            max(est.depth_m, 0.0), est.water_mass_kg)

    # --- commands -------------------------------------------------------------------------
    def set_setpoint(self, depth_m: float) -> str:
        """The plain setpoint topic: '' or why it is refused. Preempts an active goal."""
        if math.isnan(depth_m) or not 0.0 <= depth_m <= self.rated_depth_m:
            return f"setpoint {depth_m} m refused: outside [0, {self.rated_depth_m}] m"
        if self.mode == MODE_EMERGENCY:
            return "setpoint refused: emergency surface is latched (set_mode idle first)"
        self._end_goal(ge.EVENT_PREEMPTED, "preempted by a depth_setpoint")
        self._depth_mode(self._clip(depth_m)[0])
        return ""

    def set_mode(self, mode: int) -> str:
        """The set_mode service: '' or why it is refused."""
        if mode not in MODE_NAMES:
            return f"unknown mode {mode}"
        if mode == MODE_DEPTH:
            self._depth_mode(self.setpoint_m if self.mode == MODE_DEPTH
                             else self._clip(self.estimator.state.depth_m)[0])
            return ""
        if mode == MODE_EMERGENCY:
            self._end_goal(ge.EVENT_ABORTED, "emergency surface")
        else:
            self._end_goal(ge.EVENT_ABORTED, "controller set idle")
        self.mode = mode
        self.braking, self._brake_dir = False, 0
        self.controller.set_safe_mode(mode == MODE_EMERGENCY)
        self._save_state()
        return ""

    # --- goals ----------------------------------------------------------------------------
    def check_goal(self, spec: ge.GoalSpec) -> str:
        """'' if a goal can be accepted, else why not."""
        if self.mode == MODE_EMERGENCY and not ge.rejection(spec, self.rated_depth_m):
            return "goal rejected: emergency surface is latched"
        return ge.rejection(spec, self.rated_depth_m)

    def start_goal(self, goal_id: str, spec: ge.GoalSpec) -> str:
        """Accept and start a goal (preempting the active one): '' or why it is refused."""
        reason = self.check_goal(spec)
        if reason:
            return reason
        self._end_goal(ge.EVENT_PREEMPTED, f"preempted by goal {goal_id}")
        target, note = self._clip(spec.target_depth_m)
        mode = spec.energy_mode or (ge.ENERGY_MODE_ECONOMY if self._economy_default
                                    else ge.ENERGY_MODE_FAST)
        tolerance = spec.tolerance_m or self.cfg.default_tolerance_m
        timeout = spec.timeout_s or self.cfg.default_timeout_s
        start_t = self.last_t_s if self.estimator.started else math.nan
        depth = self.estimator.state.depth_m
        self.goal = ge.ActiveGoal(goal_id, spec, target, tolerance, mode,
                          GoalTracker(target, tolerance, spec.hold_time_s, timeout,
                                      start_t if start_t is not None else math.nan,
                                      depth, self.pump_energy_j),
                          self.pump_energy_j, note)
        self.controller.set_energy_mode(mode == ge.ENERGY_MODE_ECONOMY)
        self._depth_mode(target)
        self._emit(ge.EVENT_ACCEPTED, self.goal, note or "accepted")
        return ""

    def cancel_goal(self, goal_id: str) -> bool:
        """Cancel: brake and hold where the vehicle comes to rest (module docstring)."""
        if self.goal is None or self.goal.goal_id != goal_id:
            return False
        est = self.estimator.state
        stop = self.controller.stopping_depth_m(est.depth_m, est.velocity_mps,
                                                est.net_buoyancy_kg, est.water_mass_kg)
        # never beyond the canceled target: its plan already stops there
        lo, hi = sorted((self.goal.tracker.start_depth_m, self.goal.target_m))
        if lo <= est.depth_m <= hi:
            stop = min(stop, self.goal.target_m) if self.goal.tracker.direction > 0 \
                else max(stop, self.goal.target_m)
        self._end_goal(ge.EVENT_CANCELED, f"canceled at {est.depth_m:.2f} m: braking, then "
                                          f"holding where it stops (~{stop:.2f} m)")
        self.setpoint_m = stop
        self.braking = True
        moving = abs(est.velocity_mps) > BRAKE_END_SPEED_MPS
        self._brake_dir = (1 if est.velocity_mps > 0.0 else -1) if moving else 0
        self._save_state()
        return True

    def _brake(self, est) -> LoopCommand | None:
        """Cancel's first part: the pump at its maximum against the motion (the shortest
        stop the hydraulics allow) until the vehicle is slow or neutral; then the
        controller, reset on the estimate, holds where braking from there stops."""
        s = self._brake_dir
        if s * est.velocity_mps > BRAKE_END_SPEED_MPS and s * est.net_buoyancy_kg > 0.0:
            drain, fill = self.controller._rate_limits(max(est.depth_m, 0.0),
                                                       est.water_mass_kg)
            return LoopCommand(CMD_RATE, -s * (drain if s > 0 else fill))
        self._brake_dir = 0
        self.setpoint_m = self._clip(self.controller.stopping_depth_m(
            est.depth_m, est.velocity_mps, est.net_buoyancy_kg, est.water_mass_kg))[0]
        self._reset_controller(est)
        self._save_state()
        return None

    def active_result(self) -> ge.GoalResult | None:
        """The active goal's figures so far (outcome EVENT_ACCEPTED: still running)."""
        g = self.goal
        return None if g is None else ge.result_of(g, ge.EVENT_ACCEPTED, "running",
                                                   self.energy)

    def pop_events(self) -> list[ge.GoalEvent]:
        events, self._events = self._events, []
        return events

    def feedback(self) -> tuple[str, GoalTracker, str] | None:
        """(goal id, its tracker, a note) of the active goal, or None."""
        g = self.goal
        return None if g is None else (g.goal_id, g.tracker, g.note)

    # --- what the node publishes ----------------------------------------------------------
    @property
    def phase(self) -> str:
        if self.mode == MODE_EMERGENCY:
            return PHASE_SAFE
        if self.mode != MODE_DEPTH:
            return PHASE_IDLE
        if self.braking:
            return PHASE_BRAKE
        return self.last_output.phase if self.last_output is not None else PHASE_IDLE

    @property
    def economy(self) -> bool:
        return self.controller.economy

    def no_return(self) -> tuple[float, float]:
        """(no-return depth of the present excess, margin to it) [m]; inf when light."""
        est = self.estimator.state
        excess = max(est.net_buoyancy_kg, 0.0)
        if self.cap is None or excess <= 0.0:
            return math.inf, math.inf
        return (self.cap.no_return_depth_m(excess), self.cap.margin_m(est.depth_m, excess))

    @property
    def leak_warning(self) -> str:
        return self.leak.warning(self.cfg.leak_warn_kg)

    # --- internals ------------------------------------------------------------------------
    def _clip(self, depth_m: float) -> tuple[float, str]:
        lo, hi = self.controller.setpoint_limits_m()
        target = min(max(depth_m, lo), hi)
        note = ""
        if target < depth_m - 1e-9:
            note = (f"target {depth_m:.2f} m clipped to {target:.2f} m (rated depth "
                    f"{self.rated_depth_m:.1f} m less the {self.controller.cfg.rated_margin_m:.2f}"
                    f" m hold margin, or the sea floor's)")
        return target, note

    def _depth_mode(self, depth_m: float) -> None:
        if self.mode != MODE_DEPTH:
            self.controller.set_safe_mode(False)
            if self.estimator.started:
                self._reset_controller(self.estimator.state)
            else:
                self._reset_pending = True
        self.mode = MODE_DEPTH
        self.setpoint_m = depth_m
        self.braking = False
        self._brake_dir = 0
        self._save_state()

    def _reset_controller(self, est) -> None:
        self.controller.reset(est.depth_m, est.velocity_mps, est.net_buoyancy_kg)
        self._reset_pending = False

    def _on_first_sample(self, t_s: float, est) -> None:
        """Respawn: resume the saved setpoint, or hold the depth found if submerged."""
        if self.goal is not None and math.isnan(self.goal.tracker.start_t_s):
            self.goal.tracker.start_t_s = t_s
        if not self._fresh_start or self.mode != MODE_IDLE:
            return
        self._fresh_start = False
        saved = self._restored
        if saved is not None:
            self.estimator.x[3] = saved.buoyancy_bias_kg
            self.controller.set_energy_mode(saved.energy_economy)
            if saved.mode == MODE_DEPTH:
                self._depth_mode(saved.setpoint_m)
                if saved.goal_id:
                    self._events.append(ge.GoalEvent(
                        saved.goal_id, ge.EVENT_ABORTED, t_s, saved.goal_target_m, 0.0, 0.0,
                        ge.ENERGY_MODE_DEFAULT, math.nan, math.nan, est.depth_m, est.depth_m,
                        0.0, 0.0, 0.0, 0.0, "controller restarted; holding the goal's "
                        "setpoint"))
            elif saved.mode == MODE_EMERGENCY:
                self.set_mode(MODE_EMERGENCY)
        elif not est.pinned and est.depth_m > self.estimator.cfg.surface_band_m:
            self._depth_mode(self._clip(est.depth_m)[0])

    def _track_goal(self, t_s: float, est) -> None:
        g = self.goal
        if g is None or not self.estimator.started:
            return
        tr = g.tracker
        if math.isnan(tr.start_t_s):
            tr.start_t_s = t_s
        if not est.pinned:
            g.peak_buoyancy_kg = max(g.peak_buoyancy_kg, tr.direction * est.net_buoyancy_kg)
        outcome = tr.update(t_s, est.depth_m, self.pump_energy_j)
        if not g.arrived_sent and not math.isnan(tr.arrival_time_s):
            g.arrived_sent = True
            self._emit(ge.EVENT_ARRIVED, g, "arrived")
        if outcome.done:
            msg = outcome.message + (f"; {g.note}" if g.note else "")
            self._end_goal(ge.EVENT_SUCCEEDED if outcome.success else ge.EVENT_ABORTED, msg)

    def _end_goal(self, event: int, message: str) -> None:
        g = self.goal
        if g is None:
            return
        self.goal = None
        self._emit(event, g, message)
        self.results[g.goal_id] = ge.result_of(g, event, message, self.energy)

    def _emit(self, event: int, g: ge.ActiveGoal, message: str) -> None:
        t = self.last_t_s if self.last_t_s is not None else math.nan
        self._events.append(ge.event_of(g, event, t, message, self.energy))

    def _watch_leak(self, t_s: float, est) -> None:
        if not est.pinned:                   # submerged only: pinned, the bias is frozen
            self.leak.sample(t_s, est.buoyancy_bias_kg)

    def _save_state(self) -> None:
        if not self.state_file:
            return
        g = self.goal
        t = self.last_t_s if self.last_t_s is not None else math.nan
        write_state(self.state_file, LoopState(
            self.mode, self.setpoint_m, self.controller.economy,
            float(self.estimator.state.buoyancy_bias_kg), t,
            g.goal_id if g else "", g.target_m if g else math.nan))
        self._last_state_s = t if math.isfinite(t) else -math.inf

