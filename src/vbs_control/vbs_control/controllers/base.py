"""The depth-controller interface and what every strategy shares.

``vbs_control.controllers.make_controller(name, profile, **overrides)`` -> a DepthController;
``ctrl.update(t_s, estimate, setpoint_m)`` -> ControlOutput. A strategy (a sibling module in
``controllers/``, registered in ``controllers.STRATEGIES``, its own parameters a ``Params``
dataclass) only implements ``_feedback``:
the ballast rate from the estimate and the reference point. This base class does the rest,
the same for every strategy:
- setpoint limits: the surface and min(rated depth, sea floor - margin);
- the reference trajectory (reference.py): no step jumps, achievable rates;
- actuator limits (the pump's max rate at this depth / back-pressure, tank empty/full,
  no filling below the rated depth) with a ``saturated`` flag for anti-windup;
- the output stage against valve chatter: the pump cannot run below its 9 V flow, so a
  small |rate| becomes on/off with hysteresis (on above ``on_fraction`` of the 9 V flow,
  off below ``off_fraction``) and a minimum dwell in each state;
- safe mode: drain at the maximum rate (emergency surface), reference following the estimate;
- no-return: with a heaviness cap (``set_heavy_cap``, vbs_control.recovery) the reference
  and the fill are never heavier than an emergency drain from the present depth can stop
  above the rated depth, and the deepest setpoint is the rated depth less ``rated_margin_m``;
  descending above the cap (it falls with depth) the transit drains, whatever its speed
  loop wants: a drag the model underrates keeps the vehicle behind the reference's speed,
  whose dB is the model's and below the cap, while the tank holds more (a 0 -> 60 m dive
  with 0.8 x the true drag went on 2.45 kg heavy past 30 m, and the driver dropped its
  weight at 34 m); and once the vehicle's speed towards a target more than
  ``hold.exit_error_m`` away needs 1.2 x the distance left on the braking curve
  (reference.PAST_CURVE_FACTOR; a vehicle braking on it needs up to 1.1 x), it brakes at
  the full rate, whatever the feedback wants (a reference chased from behind after a force
  the estimate had not seen, a density step: sliding_mode filled on to 2.1 kg at 0.7 m/s
  6 m short of a 35 m goal and went on to 54 m);
- stopping-distance envelope (``set_light_cap`` with a tighter heaviness cap,
  vbs_control.recovery.StopEnvelope): nor lighter than a full-rate fill stops within it;
- energy mode (``set_energy_mode``, controllers/economy.py): economy caps the reference's
  speed at ``economy_speed_mps`` (less water moved, eq. 19's dB smaller) and coasts: once
  the vehicle cruises near that speed, far from the braking curve, the valves stay closed
  and the reference follows the vehicle (every correction at depth is a pump run, and a fill
  past neutral a pump proof); the start and the brake are the normal law's, or, for a
  cruise on no more dB than the hold's own steps (with mass steps), ONE mass step each
  sized from eq. 17 (the cruise's dB; vbs_control.brake_step) with the valves closed after;
- the drag the estimator learns (``follow_drag``; vbs_control.estimator's epsilon): once
  the filter is sure the hull's drag is off the model's by more than DRAG_MIN_ERROR, the
  controller, its reference and its hold plan with the learnt C_D (the feed-forward dB of a
  speed, the braking curve, eq. 17's accelerations): with the controller's C_D 20 % low a
  0 -> 30 m dive overshot 4.0 m and a 0 -> 60 m one cost the drop weight (the driver's
  no-return margin gone at 34 m); now 0.10 m and no release;
- a start on a fresh estimate: submerged and at rest, a transit moves no ballast until
  the dB estimate's standard deviation is below ``start_max_sd_kg`` (or ``start_max_wait_s``
  has passed): a controller started or respawned at depth fuses its first seconds of depth
  noise into a 0.5 kg-wide bias prior (+-0.2 kg of dB estimate, which the transit's
  feedback would act on; with the driver's pump proof at the start of the dive, overshoots
  of 1-4 m at the goal);
- ``stopping_depth_m``: where braking at the reference's braking rate from the present
  state stops (a canceled goal holds there);
- the hold (hold.py): once the reference has stopped at the setpoint and the vehicle is
  close and slow, the ballast is moved in short manoeuvres to the mass that keeps the
  vehicle in a narrow limit cycle, valves closed in between (phase "hold", still a rate
  command: the node needs no change); beyond ``hold.exit_error_m`` or too fast, transit.
Tuning is derived from the model (see reference.loop_bandwidth_radps), not hand-picked.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

from ..config import ControllerConfig
from ..hold import HoldRegulator
from ..model import VehicleModel
from ..reference import ReferencePoint, ReferenceTrajectory, loop_bandwidth_radps
from .economy import EconomyMixin

PHASE_TRANSIT = "transit"
PHASE_HOLD = "hold"
PHASE_SAFE = "safe"
# the hold is left above this x the speed it accepts on entry (hysteresis: no flip-flop)
HOLD_EXIT_SPEED_HYSTERESIS = 1.5
HELD_RATE_KGPS = 0.01     # [kg/s] a transit command this large must be applied ...
HELD_AFTER_S = 0.3        # [s] ... within this long (the sequencer, one frame's lag)
START_MOVED_M = 0.3       # [m] a start waits for the dB estimate only while it moves less
CAP_DRAIN_TIME_S = 1.0    # [s] an excess over the heaviness cap is drained in about this
DRAG_STEP = 0.02          # [-] the controller's model follows the drag estimate in these steps
DRAG_MIN_ERROR = 0.1      # [-] ... once it is off the model's by more than this (and 3 sd)


@dataclass(frozen=True)
class ControlOutput:
    rate_kg_s: float                # ballast rate command, + fills [kg/s]
    reference_depth_m: float
    reference_velocity_mps: float
    saturated: bool                 # the command was clipped by an actuator limit
    phase: str                      # "transit" | "hold" | "safe"
    unclipped_rate_kg_s: float = 0.0  # what the feedback asked for before limits [kg/s]
    mass_step_kg: float = 0.0       # hold with mass steps: a new step to send now [kg]


class DepthController(EconomyMixin, ABC):
    """Base of every strategy; see the module docstring."""

    name = "base"
    # the strategy's own parameters: a dataclass of vbs_sim.parameters.param() fields, its
    # instance the constructor's third argument (the node's ``<name>.*`` parameters)
    Params: ClassVar[type]

    def __init__(self, model: VehicleModel, config: ControllerConfig):
        self.model = model
        self._nominal_model, self._drag_scale = model, 1.0
        self.cfg = config
        self.reference = ReferenceTrajectory(model, config.reference)
        self.hold = HoldRegulator(model, config.hold)
        self._safe = False
        self.heavy_cap: Callable[[float], float] | None = None
        self.light_cap: Callable[[float], float] | None = None
        self.economy = False
        self.applied_rate_kgps: float | None = None   # [kg/s] what the driver applies (loop)
        self.reset()

    def set_heavy_cap(self, cap: Callable[[float], float] | None) -> None:
        """cap(depth) -> the largest net buoyancy [kg] to plan there (None: tank only)."""
        self.heavy_cap = cap
        self.reference.heavy_cap = cap

    def set_light_cap(self, cap: Callable[[float], float] | None) -> None:
        """cap(depth) -> the largest lightness [kg] (light +) to plan there (None: tank)."""
        self.light_cap = cap
        self.reference.light_cap = cap

    def set_caps(self, heavy: Callable[[float], float] | None,
                 light: Callable[[float], float] | None) -> None:
        """Both caps (vbs_control.recovery.planning_caps)."""
        self.set_heavy_cap(heavy)
        self.set_light_cap(light)

    def set_mass_steps(self, enabled: bool) -> None:
        """The hold moves the ballast by MODE_MASS_STEP pulses (hold.py, 3)."""
        self.hold.step_mode = bool(enabled)

    @property
    def mass_steps(self) -> bool:
        return self.hold.step_mode

    # -- public API -----------------------------------------------------------------------
    def reset(self, depth_m: float = 0.0, velocity_mps: float = 0.0,
              net_buoyancy_kg: float = 0.0) -> None:
        self.reference.reset(depth_m, velocity_mps, net_buoyancy_kg)
        self._t_last: float | None = None
        self._pump_dir = 0
        self._t_switch = -math.inf
        self._holding = False
        self._hold_target_m = math.nan
        self.hold.reset()
        self._reset_strategy()
        self._asked_kgps, self._held_s = 0.0, 0.0
        self._started, self._start_wait_t_s, self._start_z_m = False, math.nan, math.nan
        self._reset_economy()

    def set_safe_mode(self, enabled: bool) -> None:
        self._safe = bool(enabled)

    @property
    def safe_mode(self) -> bool:
        return self._safe

    def setpoint_limits_m(self) -> tuple[float, float]:
        deepest = self.model.rated_depth_m - self.cfg.rated_margin_m
        floor = self.cfg.floor_depth_m or (self.model.floor_depth_m or 0.0)
        if floor > 0.0:
            deepest = min(deepest, floor - self.cfg.floor_margin_m)
        return self.cfg.min_depth_m, deepest

    @property
    def drag_scale(self) -> float:
        """The C_D the controller plans with / the nominal model's [-] (follow_drag)."""
        return self._drag_scale

    def follow_drag(self, drag_scale: float) -> None:
        """Plan with the drag the estimator has learnt (EstimatorState.drag_scale, its
        1 + epsilon): the model of the controller, its reference and its hold becomes the
        nominal one with C_D x ``drag_scale``, re-made when that moves by DRAG_STEP (the
        estimate's dB is the tank's once the filter has the drag; with the model's drag the
        speed loop, the braking curve and the accelerations would all be off by it)."""
        if abs(drag_scale - self._drag_scale) <= DRAG_STEP:
            return
        self._drag_scale = drag_scale
        model = self._nominal_model.scaled(drag_scale=drag_scale)
        self.model = self.reference.model = self.hold.model = model

    def update(self, t_s: float, estimate, setpoint_m: float) -> ControlOutput:
        scale = getattr(estimate, "drag_scale", 1.0)
        sd = getattr(estimate, "drag_scale_sd", 0.0)
        # only a drag error the filter is sure of (its early transients reach +-0.08)
        self.follow_drag(scale if abs(scale - 1.0) > max(DRAG_MIN_ERROR, 3.0 * sd) else 1.0)
        dt = self.cfg.period_s if self._t_last is None else t_s - self._t_last
        self._t_last = t_s
        if dt <= 0.0:
            dt = self.cfg.period_s
        z, w, b = estimate.depth_m, estimate.velocity_mps, estimate.net_buoyancy_kg
        m_w = getattr(estimate, "water_mass_kg", b + self.model.neutral_water_mass_kg)
        bias = getattr(estimate, "buoyancy_bias_kg", 0.0)
        drain_max, fill_max = self._rate_limits(z, m_w)
        if (self.heavy_cap is not None and not self._holding
                and b >= self.heavy_cap(z)):
            fill_max = 0.0                       # as heavy as a drain can still undo here
        if self._safe:
            self.reference.reset(z, w, b)
            self._reset_strategy()
            self._holding = False
            return ControlOutput(-drain_max, z, w, True, PHASE_SAFE, -drain_max)
        if (self.light_cap is not None and not self._holding
                and -b >= self.light_cap(z)):
            drain_max = 0.0                      # as light as the envelope allows here
        if not self._holding and not self._start_ready(t_s, estimate):
            self.reference.reset(z, w, b)        # waits with the vehicle
            self._reset_strategy()
            self._pump_dir, self._asked_kgps = 0, 0.0
            return ControlOutput(0.0, z, w, False, PHASE_TRANSIT, 0.0)
        lo, hi = self.setpoint_limits_m()
        target = min(max(setpoint_m, lo), hi)
        w_max = self.cfg.hold.max_speed_factor * self.hold.stoppable_speed_mps(
            z, m_w, self.cfg.period_s)
        # a landing hold (hold.py, 4) is still faster than w_max until its step is sent
        too_fast = abs(w) > HOLD_EXIT_SPEED_HYSTERESIS * w_max and not self.hold.landing
        if self._holding and (abs(z - target) > self.cfg.hold.exit_error_m or too_fast
                              or abs(target - self._hold_target_m) > self.cfg.hold_band_m):
            self._leave_hold(z, w, b)
        if not self._holding and self._coast(z, w, b, m_w, target, self._db_known(estimate)):
            self.reference.reset(z, w, b)        # it follows the vehicle: no error builds up
            self._reset_strategy()
            self._pump_dir, self._asked_kgps = 0, 0.0
            step, self._step_kg = self._step_kg, 0.0
            return ControlOutput(0.0, z, w, False, PHASE_TRANSIT, 0.0, step)
        held = self._ballast_held(dt)
        if not self._holding and (abs(self.reference.z - z) > self.cfg.resync_error_m
                                  or held):
            # anti-windup of the reference itself: off by metres, or run on while the
            # ballast was held back (the driver's pump proof holds it ~2 s at a descent's
            # start): a reference chased from behind ends in an overshoot
            self.reference.reset(z, w, b)
            self._reset_strategy()
        ref = self.reference.step(dt, target, bias)
        if not self._holding:
            landing = self._landing(target, ref, z, w, b)
            if landing or self._arrived(target, ref, z, w, b, m_w):
                self._holding, self._hold_target_m = True, target
                self.hold.reset()
                self.hold.landing = landing
                # the transit's last fill or drain may still flow, or not be counted yet
                self.hold.wait_for_count(0.0 if self._pump_dir else t_s - self._t_switch,
                                         self.cfg.period_s)
        if self._holding:
            self._hold_target_m = target
            return self._hold_output(dt, z, w, b, m_w, bias, ref, drain_max, fill_max,
                                     math.sqrt(getattr(estimate, "net_buoyancy_var_kg2", 0.0)))
        u_raw = self._feedback(dt, estimate, ref, drain_max, fill_max)
        excess = b - self.heavy_cap(z) if self.heavy_cap is not None and w > 0.0 else 0.0
        if excess > 0.0:
            # heavier than a drain can undo from here (the cap falls with depth): drain,
            # whatever the speed loop wants (a drag the model underrates keeps the vehicle
            # behind the reference's speed, whose dB is the model's, below the cap)
            u_raw = min(u_raw, -excess / CAP_DRAIN_TIME_S)
        # (not in the landing's last metre: the braked approach lands with its own step)
        past = self.reference.past_braking_curve(z, w, m_w, target, self.cfg.hold.exit_error_m)
        if past:                                 # brake now, at the full rate
            u_raw = -drain_max if past > 0 else fill_max
        u = min(max(u_raw, -drain_max), fill_max)
        saturated = u != u_raw
        self._after_limits(u_raw, u)
        u = self._output_stage(t_s, u, z, m_w)
        self._asked_kgps = u
        return ControlOutput(u, ref.depth_m, ref.velocity_mps, saturated, PHASE_TRANSIT, u_raw)

    def _start_ready(self, t_s: float, estimate) -> bool:
        """False while a transit from rest (the depth within START_MOVED_M of where the wait
        began), submerged, waits for the dB estimate (module docstring); once True, True
        until ``reset`` (the next goal or setpoint)."""
        if self._started:
            return True
        if math.isnan(self._start_wait_t_s):
            self._start_wait_t_s, self._start_z_m = t_s, estimate.depth_m
        sd = math.sqrt(getattr(estimate, "net_buoyancy_var_kg2", 0.0))
        # (the velocity estimate of such a filter is as noisy as its dB: the depth moved
        # tells a vehicle already under way)
        self._started = (bool(getattr(estimate, "pinned", False))
                         or sd <= self.cfg.start_max_sd_kg
                         or abs(estimate.depth_m - self._start_z_m) > START_MOVED_M
                         or t_s - self._start_wait_t_s >= self.cfg.start_max_wait_s)
        return self._started

    def _ballast_held(self, dt: float) -> bool:
        """True while the driver has not applied the direction of the last transit command
        (|rate| >= HELD_RATE_KGPS) for HELD_AFTER_S: it held the ballast back (its pump proof
        holds ~2 s before a fill past neutral, an interlock refused), so the reference waits
        with the vehicle. ``applied_rate_kgps`` is the flow the driver reported applying (the
        loop sets it; None: not known, never held). A dead pump is not held: the driver runs
        it, the reference goes on and the drain stays asked (its no-flow detectors need it)."""
        asked, applied = self._asked_kgps, self.applied_rate_kgps
        self._asked_kgps = 0.0
        if abs(asked) < HELD_RATE_KGPS or applied is None or applied * asked > 0.0:
            self._held_s = 0.0
            return False
        self._held_s += dt
        return self._held_s >= HELD_AFTER_S

    # -- hold -----------------------------------------------------------------------------
    def _arrived(self, target: float, ref: ReferencePoint, z: float, w: float, b: float,
                 m_w: float) -> bool:
        """Hand over to the hold when the reference has stopped at the setpoint and the
        vehicle is close and slow: within the hold band of it and slower than a few times what
        one resolution step of the hold stops within its band (hold.max_speed_factor)."""
        w_res = self.hold.stoppable_speed_mps(z, m_w, self.cfg.period_s)
        return (abs(target - ref.depth_m) < self.cfg.hold.band_m
                and abs(ref.velocity_mps) < w_res and abs(target - z) < self.cfg.hold_band_m
                and abs(w) < self.cfg.hold.max_speed_factor * w_res
                and abs(b) <= max(self.hold.max_buoyancy_kg(
                    self.hold.resolution_kg(z, m_w, self.cfg.period_s)),
                    self.cfg.hold.step_entry_buoyancy_kg if self.hold.step_mode else 0.0))

    def _landing(self, target: float, ref: ReferencePoint, z: float, w: float,
                 b: float) -> bool:
        """Mass steps: hand over a braked approach (hold.py, 4): within hold_band_m, the
        braking over (neither the reference's dB nor the pump moving against the motion
        any more), and the net buoyancy, at most hold.step_landing_buoyancy_kg, stops the
        vehicle within hold.band_m of the setpoint if held."""
        c = self.cfg.hold
        if (not self.hold.step_mode or abs(target - z) >= self.cfg.hold_band_m
                or abs(b) > c.step_landing_buoyancy_kg or self._pump_dir * w < 0.0
                or ref.rate_kg_s * w < 0.0):
            return False
        e_stop = self.hold.stop_error_m(z - target, w, b)
        return e_stop is not None and abs(e_stop) <= c.band_m

    def _leave_hold(self, z: float, w: float, b: float) -> None:
        self._holding = False
        self.hold.reset()
        self.reference.reset(z, w, b)
        self._reset_strategy()

    def _hold_limits(self, z: float, bias: float) -> tuple[float, float]:
        """(lowest, highest) net buoyancy the hold may plan [kg]: the tank's margins, the
        heaviness cap and the stop envelope."""
        m, margin = self.model, self.cfg.tank_margin_kg
        n = m.neutral_water_mass_kg
        b_lim = (m.water_min_kg + margin - n + bias, m.water_max_kg - margin - n + bias)
        if self.heavy_cap is not None:
            b_lim = (b_lim[0], min(b_lim[1], max(self.heavy_cap(z), 0.0)))
        if self.light_cap is not None:
            b_lim = (max(b_lim[0], -max(self.light_cap(z), 0.0)), b_lim[1])
        return b_lim

    def amend_step_kg(self, estimate, coming_kg: float, ahead_s: float = 0.0
                      ) -> float | None:
        """A hold's mass step the driver holds back, planned again now
        (hold.HoldRegulator.amend_step_kg); None: not holding, or nothing to change."""
        if not (self._holding and self.hold.step_mode):
            return None
        e = estimate
        return self.hold.amend_step_kg(
            e.depth_m, e.velocity_mps, e.net_buoyancy_kg, e.water_mass_kg, self._hold_target_m,
            self.cfg.period_s, self._hold_limits(e.depth_m, e.buoyancy_bias_kg), coming_kg,
            ahead_s)

    def _hold_output(self, dt, z, w, b, m_w, bias, ref, drain_max, fill_max,
                     b_sd: float = 0.0) -> ControlOutput:
        b_lim = self._hold_limits(z, bias)
        # the hold regulates to the setpoint itself (at rest, neutral): the reference's
        # nominal model cannot fill below the rated depth and would lead it astray there
        cmd = self.hold.update(dt, z, w, b, m_w, self._hold_target_m, drain_max, fill_max,
                               b_lim, b_sd)
        u = cmd.rate_kg_s
        self._pump_dir = (u > 0.0) - (u < 0.0)
        return ControlOutput(u, ref.depth_m, ref.velocity_mps, False, PHASE_HOLD, u,
                             cmd.step_kg)

    def stopping_depth_m(self, depth_m: float, velocity_mps: float, net_buoyancy_kg: float,
                         water_mass_kg: float) -> float:
        """Depth where braking from this state at the reference's braking rate stops, within
        the setpoint limits (ReferenceTrajectory.stopping_depth_m; a canceled goal holds
        there). At rest: the present depth."""
        return self.reference.stopping_depth_m(depth_m, velocity_mps, net_buoyancy_kg,
                                               water_mass_kg, self.setpoint_limits_m())

    # -- shared pieces ------------------------------------------------------------------
    def _rate_limits(self, depth_m: float, water_mass_kg: float) -> tuple[float, float]:
        m = self.model
        fill = m.max_rate_kgps(+1, depth_m, water_mass_kg)
        drain = m.max_rate_kgps(-1, depth_m, water_mass_kg)
        if water_mass_kg >= m.water_max_kg - self.cfg.tank_margin_kg or (
                depth_m >= m.fill_limit_depth_m(self.cfg.fill_margin_counts)):
            fill = 0.0
        if water_mass_kg <= m.water_min_kg + self.cfg.tank_margin_kg:
            drain = 0.0
        return drain, fill

    def _output_stage(self, t_s: float, u: float, depth_m: float, water_mass_kg: float) -> float:
        """On/off with hysteresis below the pump's minimum flow, and a minimum OFF time
        before the pump may start again (turning off is never delayed: a pulse at depth,
        where the open fill valve alone lets in ~0.1 kg/s, must stay short)."""
        direction = (u > 0.0) - (u < 0.0)
        q_min = self.model.min_rate_kgps(direction or 1, depth_m, water_mass_kg)
        mag = abs(u)
        if self._pump_dir != 0:
            want_on = mag >= self.cfg.off_fraction * q_min and direction == self._pump_dir
        else:
            want_on = mag >= self.cfg.on_fraction * q_min
        new_dir = direction if want_on else 0
        if new_dir != 0 and self._pump_dir == 0 and mag < q_min and (
                t_s - self._t_switch < self.cfg.min_dwell_s):
            new_dir = 0                            # small correction: wait the minimum off time
        if new_dir != self._pump_dir and self._pump_dir != 0:
            self._t_switch = t_s                   # the pump stops now: off time starts
        self._pump_dir = new_dir
        if new_dir == 0:
            return 0.0
        return new_dir * max(mag, q_min)

    def scheduled_bandwidth_radps(self, drain_max: float, fill_max: float) -> float:
        """Gain scheduling: the loop bandwidth for the WEAKER of the two rates available
        here (draining at 60 m is ~5x slower than filling), so that a depth error of
        linear_distance_m saturates neither direction (reference.loop_bandwidth_radps)."""
        rates = [r for r in (drain_max, fill_max) if r > 0.0]
        u = min(rates) if rates else self.model.max_rate_kgps(+1, 0.0,
                                                              self.model.neutral_water_mass_kg)
        return loop_bandwidth_radps(self.model, u, self.cfg.linear_distance_m)

    # -- strategy hooks -----------------------------------------------------------------
    @abstractmethod
    def _feedback(self, dt_s: float, estimate, ref: ReferencePoint, drain_max: float,
                  fill_max: float) -> float:
        """Ballast rate [kg/s] (+ fills) before limits."""

    def _after_limits(self, u_raw: float, u: float) -> None:
        """Anti-windup hook: called with the rate before and after the limits."""
        return None

    def _reset_strategy(self) -> None:
        """Clear integrators and filters."""
        return None
