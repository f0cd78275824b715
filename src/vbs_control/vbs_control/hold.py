"""Depth hold: the tank at (almost) the neutral water mass, valves closed, few manoeuvres.

Physics (eq. 14-17): with the valves closed the water mass is constant, and the hull and the
air-cushion tank are passive. The model has no compressibility (constant V_di, constant
density), so nothing restores depth: a closed tank exactly at the neutral mass would hold
for ever, and a mass error dm makes the vehicle drift with a = g dm / (m + m_a) (drag is
quadratic: it barely damps a slow drift). The tank cannot be set exactly: the actuator
moves water in quanta (vbs_control.model.pulse_quantum_kg: at 60 m one fill pulse passes
~20 g through the open valve, one drain period ~1.1 g at the pump's 9 V flow) and the flow
sensor sees it in pulses of ~2.3 g. So a hold is a limit cycle, and what can be chosen is
its shape. The one with the fewest manoeuvres is the bang-bang "bounce": the vehicle coasts
between -band and +band, and the buoyancy changes sign once per half cycle, when it is
moving away from the setpoint; with a resolution r (a = g r / (m + m_a)) the period is
4 sqrt(2 band / a) and the RMS error about 0.73 band (parabolic arcs).

1. Plan (``planned_buoyancy_kg``): while the vehicle moves AWAY from the setpoint, the net
   buoyancy must stop it at the band edge: deceleration w^2 / (2 room) (room: distance to
   the edge), less the drag's help (~k w^2 / 2 over the stop, eq. 13), i.e.
       dB_new = -sign(w) (m + m_a) / g (w^2 / (2 room) - k w^2 / (2 (m + m_a))).
   Nothing is done while the present buoyancy already stops it in time, or the change is
   below the resolution (it is then done later, when it has grown). Outside the band at
   rest: one resolution step back towards the setpoint. The estimator's buoyancy bias is
   in dB_est, so this is also the integral action (nothing to wind up).
2. Manoeuvre: the tank is moved to water_mass + (dB_new - dB_est), a fixed target (noise
   does not re-plan it mid-way), with the flow that still passes while the valve closes
   accounted for; a fill at depth that overshoots by most of its ~20 g quantum drains back
   once. Then the valves stay closed for at least ``dwell_s``.
3. Gram-level steps (``step_mode``, the driver's BallastCommand.MODE_MASS_STEP): the
   manoeuvre is ONE timed pulse of exactly dB_new - dB_est that the Uno times in
   milliseconds (a 1 ms valve pulse moves ~0.1 g at 60 m), so the plan's resolution is
   ``step_resolution_kg`` instead of the rate path's quanta, no fill overshoots and no
   drain-back is needed; the estimator adds the step the driver reports (its model
   estimate: the flow sensor cannot resolve it) to the tank water. Between steps the valves
   stay closed at least ``step_dwell_s`` (the step moved, the depth tells what it did), and
   nothing is planned until the dB estimate's standard deviation is below
   ``step_max_sd_kg`` (a hold entered right after a respawn waits for the filter).
4. Landing (step mode, the hold's first step): the transit hands over as soon as its brake
   has ended and the net buoyancy held would stop the vehicle within ``band_m`` of the
   setpoint (``stop_error_m``: eq. 17-18 integrated with dB constant), still light (a
   descent) or heavy (an ascent) by up to ``step_landing_buoyancy_kg``. The step that ends
   the braking is timed so that its ramp ends as the vehicle stops: dB goes from dB_est to
   the target linearly over the pulse (``step_duration_s``), so the speed it still takes off
   is about |a| T_p / 2, and the pulse starts ``step_latency_s`` after the command (0 in the
   simulated graph, whose lockstep applies the answer to a frame at that frame; ~0.1 s in
   HIL's co-simulation); so it is sent at the control period nearest to
   |w| = |a| (T_p / 2 + step_latency_s), i.e. as soon as |w| <= |a| (T_p / 2 +
   step_latency_s + dt / 2) (eq. 17): the period's quantum then leaves at most |a| dt / 2
   of speed (1.4 mm/s at 30 m) instead of |a| dt. Sent at rest instead, the vehicle would
   already move back at |a| x the pulse and the latency (~15-20 mm/s at 30 m: the limit
   cycle starts 0.1 m wide). Its target is neutral
   when the stop is within ``min_room_fraction`` x ``band_m``/2 of the setpoint, else the
   return leg's |dB| towards it (the limit cycle then starts as wide as the stop error).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vbs_sim.parameters import check_fields, param
from vbs_uno.protocol import PULSE_MS_MAX

from .model import VehicleModel

# periods after a valve closes before the flow count is final: one period of flow while the
# valve closes (vbs_drivers.sequencer) and one for the count to reach the telemetry
SETTLE_PERIODS = 2
STOP_HORIZON_S = 60.0          # [s] a buoyancy that has not stopped the vehicle by then does not
STOP_STEP_S = 0.05             # [s] integration step of stop_error_m
PULSE_MAX_S = PULSE_MS_MAX / 1000.0   # [s] longest timed pulse of the Uno


@dataclass(frozen=True)
class HoldConfig:
    """Parameters of the hold regulator (the node's ``hold.*``)."""

    band_m: float = param(0.1, "m", 1e-3, 10.0,
                          doc="turnaround depth error of the hold's limit cycle (RMS ~0.73 x)")
    start_fraction: float = param(0.5, "-", 0.0, 5.0,
                                  doc="hold resolution = this x drain quantum + 1 flow pulse")
    min_room_fraction: float = param(0.5, "-", 0.01, 1.0,
                                     doc="a stop is planned within at least this x band_m")
    return_fraction: float = param(0.5, "-", 0.0, 5.0,
                                   doc="|dB| of the return leg / the resolution")
    slow_down_steps: float = param(2.0, "-", 0.5, 20.0,
                                   doc="a return is slowed when its |dB| exceeds that by this "
                                       "many steps")
    servo_time_s: float = param(1.0, "s", 0.01, 60.0,
                                doc="a manoeuvre's mass error is pumped in about this time")
    dwell_s: float = param(2.0, "s", 0.0, 600.0,
                           doc="valves closed at least this long between manoeuvres")
    exit_error_m: float = param(1.0, "m", 0.05, 100.0,
                                doc="back to transit beyond this depth error")
    max_speed_factor: float = param(2.0, "-", 1.0, 20.0,
                                    doc="hold only below this x the speed one step stops in "
                                        "band_m")
    step_resolution_kg: float = param(0.002, "kg", 1e-5, 0.1,
                                      doc="smallest planned change with MASS_STEP pulses")
    step_dwell_s: float = param(4.0, "s", 0.0, 600.0,
                                doc="MASS_STEP: valves closed at least this long between "
                                    "steps (the depth shows what a step did)")
    step_entry_buoyancy_kg: float = param(0.06, "kg", 0.0, 1.0,
                                          doc="MASS_STEP: the hold takes over up to this |dB| "
                                              "(one step trims it; rate trims cost edges)")
    step_max_sd_kg: float = param(0.004, "kg", 1e-4, 1.0,
                                  doc="MASS_STEP: plan only once the dB estimate's standard "
                                      "deviation is below this")
    step_landing_buoyancy_kg: float = param(0.12, "kg", 0.0, 2.0,
                                            doc="MASS_STEP: the hold takes over a braked "
                                                "approach up to this |dB| and times the step "
                                                "that ends it (0: off)")
    step_latency_s: float = param(0.0, "s", 0.0, 1.0,
                                  doc="MASS_STEP: a step's command to its pulse's start (the "
                                      "landing's timing; HIL: 0.1)")

    def __post_init__(self):
        check_fields(self, "hold.")


@dataclass(frozen=True)
class HoldCommand:
    rate_kg_s: float              # ballast rate to request now, + fills [kg/s]
    target_water_mass_kg: float   # water mass the manoeuvre aims at (or now, if none) [kg]
    mass_error_kg: float          # target - water mass now [kg]
    step_kg: float = 0.0          # step_mode: a new mass step to send now, + fills [kg]


class HoldRegulator:
    """Stateful: the manoeuvre in progress (target mass, direction) and the dwell."""

    def __init__(self, model: VehicleModel, config: HoldConfig | None = None):
        self.model = model
        self.cfg = config or HoldConfig()
        self.step_mode = False               # gram-level MASS_STEP pulses (docstring, 3)
        self.reset()

    def reset(self) -> None:
        self._dir = 0                        # +1 fill, -1 drain, 0 valves closed
        self._target: float | None = None    # water mass of the manoeuvre in progress [kg]
        self._reversed = False               # it already changed direction once
        self._settle = 0                     # periods left before the count is final
        self._idle_s = math.inf              # time since the last manoeuvre ended [s]
        self.manoeuvres = 0                  # manoeuvres started (diagnostics)
        self.landing = False                 # entered braked: the first step is timed (4)

    def wait_for_count(self, closed_s: float, period_s: float) -> None:
        """Entered during (``closed_s`` = 0) or right after a transit's flow: nothing is
        planned until its water is counted, SETTLE_PERIODS + 1 periods after the valves
        closed (+1: they close in the hold's first period); ``closed_s``: closed that long
        already [s]. A step planned before would repeat what is still being counted."""
        wait_s = (SETTLE_PERIODS + 1) * period_s - closed_s
        if wait_s > 0.0:
            dwell = self.cfg.step_dwell_s if self.step_mode else self.cfg.dwell_s
            self._idle_s = min(self._idle_s, dwell - wait_s)

    @property
    def pulsing(self) -> int:
        return self._dir

    def resolution_kg(self, depth_m: float, water_mass_kg: float, period_s: float) -> float:
        """Smallest buoyancy change worth a manoeuvre [kg]: start_fraction of the drain
        quantum (the fine direction: a fill that overshoots drains back) plus one flow-sensor
        pulse (a smaller change would not even be seen)."""
        m = self.model
        q = m.pulse_quantum_kg(-1, depth_m, water_mass_kg, period_s)
        return self.cfg.start_fraction * q + m.flow_pulse_mass_kg

    def stoppable_speed_mps(self, depth_m: float, water_mass_kg: float,
                            period_s: float) -> float:
        """Speed that one resolution step stops within band_m: sqrt(2 g r band / (m + m_a))."""
        m = self.model
        r = self.resolution_kg(depth_m, water_mass_kg, period_s)
        return math.sqrt(2.0 * m.gravity_mps2 * r * self.cfg.band_m / m.inertia_kg)

    def max_buoyancy_kg(self, resolution_kg: float) -> float:
        """Largest |dB| the hold plans [kg]: what stops the fastest vehicle it keeps
        (``max_speed_factor`` x the stoppable speed) within min_room_fraction x band_m;
        faster or farther, the transit controller takes over (controller.py)."""
        c = self.cfg
        return c.max_speed_factor**2 * resolution_kg / c.min_room_fraction

    def stop_error_m(self, error_m: float, velocity_mps: float,
                     net_buoyancy_kg: float) -> float | None:
        """Depth error where the vehicle comes to rest with its net buoyancy held [m]
        (eq. 17-18 integrated), or None when that buoyancy does not stop it (it does not
        oppose the motion, or not within STOP_HORIZON_S: drag alone never stops it)."""
        m = self.model
        e, w, b = error_m, velocity_mps, net_buoyancy_kg
        if w == 0.0:
            return e
        s = 1.0 if w > 0.0 else -1.0
        if s * b >= 0.0:
            return None
        h, t = STOP_STEP_S, 0.0
        while s * w > 0.0:
            if t >= STOP_HORIZON_S:
                return None
            a = m.acceleration_mps2(w, b)                                    # eq. 17
            w_next = w + a * h
            if s * w_next <= 0.0:                     # stops within this step: w -> 0
                return e + 0.5 * w * (w / -a)
            e += 0.5 * (w + w_next) * h                                      # eq. 18
            w, t = w_next, t + h
        return e

    def step_duration_s(self, mass_kg: float, depth_m: float, water_mass_kg: float) -> float:
        """About how long the driver's timed pulse for a mass step runs [s]
        (vbs_drivers.pulses): the valve alone where the pressures push that way and it
        delivers within the longest pulse, else the pump from its 9 V flow up."""
        m = self.model
        d = 1 if mass_kg > 0.0 else -1
        dm = abs(mass_kg)
        q = m.passive_rate_kgps(d, depth_m, water_mass_kg)
        if q * PULSE_MAX_S < dm:
            q = max(q, m.min_rate_kgps(d, depth_m, water_mass_kg),
                    min(m.max_rate_kgps(d, depth_m, water_mass_kg), dm / PULSE_MAX_S))
        return dm / q if q > 0.0 else math.inf

    def planned_buoyancy_kg(self, error_m: float, velocity_mps: float, net_buoyancy_kg: float,
                            resolution_kg: float, max_buoyancy_kg: float | None = None
                            ) -> float | None:
        """Net buoyancy of the next manoeuvre, or None while none is needed (docstring, 1).
        ``max_buoyancy_kg``: the largest |dB| planned (default from the resolution)."""
        m, c = self.model, self.cfg
        b_max = self.max_buoyancy_kg(resolution_kg) if max_buoyancy_kg is None \
            else max_buoyancy_kg
        g, inertia, k = m.gravity_mps2, m.inertia_kg, m.drag_k_kgpm
        e, w, band = error_m, velocity_mps, c.band_m
        a = m.acceleration_mps2(w, net_buoyancy_kg)                          # eq. 17
        if e * w > 0.0:
            s = 1.0 if w > 0.0 else -1.0
            room = max(band - abs(e), c.min_room_fraction * band)
            a_req = max(w * w / (2.0 * room) - 0.5 * k * w * w / inertia, 0.0)
            if -s * a >= a_req:
                return None                       # the present buoyancy stops it in time
            b_stop = -s * min(inertia * a_req / g, b_max)
            if abs(b_stop - net_buoyancy_kg) >= resolution_kg or abs(e) <= band:
                return b_stop
            # outside the band, creeping away too slowly for a resolution step: see below
        # moving towards the setpoint, or at rest
        b, toward = net_buoyancy_kg, (-1.0 if e > 0.0 else 1.0)
        r_ret = c.return_fraction * resolution_kg
        if toward * b > r_ret + c.slow_down_steps * resolution_kg:
            return toward * r_ret                 # returning too fast: slow it (damping)
        w_res = math.sqrt(2.0 * g * resolution_kg / inertia * band)  # speed one step stops
        if abs(e) > band and toward * w < 0.5 * w_res and toward * b < r_ret:
            # outside the band and not coming back (or creeping): one step towards it
            return toward * (max(toward * b, 0.0) + resolution_kg)
        return None

    def update(self, dt_s: float, depth_m: float, velocity_mps: float, net_buoyancy_kg: float,
               water_mass_kg: float, target_depth_m: float, drain_max_kgps: float,
               fill_max_kgps: float, b_limits_kg: tuple[float, float],
               net_buoyancy_sd_kg: float = 0.0) -> HoldCommand:
        """One control period: (rate to request, target mass, mass error)."""
        m, c = self.model, self.cfg
        limits = {1: fill_max_kgps, -1: drain_max_kgps}
        self._idle_s += dt_s
        if self.step_mode:
            # not converged yet (e.g. a respawn); a landing's step (4) is sized by the
            # braking's tens of grams, not by the estimate's few
            if net_buoyancy_sd_kg > c.step_max_sd_kg and not self.landing:
                return HoldCommand(0.0, water_mass_kg, 0.0)
            return self._step_update(depth_m, velocity_mps, net_buoyancy_kg, water_mass_kg,
                                     target_depth_m, dt_s, limits, b_limits_kg)
        if self._target is None and self._idle_s >= c.dwell_s:
            res = self.resolution_kg(depth_m, water_mass_kg, dt_s)
            b_new = self.planned_buoyancy_kg(depth_m - target_depth_m, velocity_mps,
                                             net_buoyancy_kg, res)
            if b_new is not None:
                dm = min(max(b_new, b_limits_kg[0]), b_limits_kg[1]) - net_buoyancy_kg
                d = 1 if dm > 0.0 else -1
                if limits[d] > 0.0 and abs(dm) >= res:
                    self._target, self._dir, self._reversed = water_mass_kg + dm, d, False
                    self.manoeuvres += 1
                    # a started manoeuvre opens its valve at least once (at depth a fill
                    # passes more than asked: it drains back)
                    rate = self._rate(d, abs(dm), depth_m, water_mass_kg, limits[d])
                    return HoldCommand(d * rate, self._target, dm)
        if self._target is None:
            return HoldCommand(0.0, water_mass_kg, 0.0)
        d = self._dir
        error = self._target - water_mass_kg
        if d == 0:
            # settling: the valve has closed; wait until the flow sensor has counted what
            # passed meanwhile, then come back once if it overshot (a fill at depth passes
            # most of a ~20 g quantum however little was asked)
            self._settle -= 1
            if self._settle > 0:
                return HoldCommand(0.0, self._target, error)
            back = 1 if error > 0.0 else -1
            quantum = m.pulse_quantum_kg(back, depth_m, water_mass_kg, dt_s)
            if (not self._reversed and limits[back] > 0.0
                    and back * error > 0.5 * quantum + m.flow_pulse_mass_kg):
                self._dir, self._reversed = back, True
                rate = self._rate(back, back * error, depth_m, water_mass_kg, limits[back])
                return HoldCommand(back * rate, self._target, error)
            self._target, self._idle_s = None, 0.0
            return HoldCommand(0.0, water_mass_kg, error)
        committed = m.passive_rate_kgps(d, depth_m, water_mass_kg) * dt_s
        remaining = d * error - committed          # still to move after what is committed
        rate = self._rate(d, remaining, depth_m, water_mass_kg, limits[d])
        if limits[d] <= 0.0 or remaining <= 0.5 * rate * dt_s:
            self._dir, self._settle = 0, SETTLE_PERIODS
            return HoldCommand(0.0, self._target, error)
        return HoldCommand(d * rate, self._target, error)

    def _step_update(self, depth_m, velocity_mps, net_buoyancy_kg, water_mass_kg,
                     target_depth_m, dt_s, limits, b_limits_kg) -> HoldCommand:
        """Step mode: one planned mass step, then valves closed for step_dwell_s."""
        if self._idle_s < self.cfg.step_dwell_s:
            return HoldCommand(0.0, water_mass_kg, 0.0)
        res = self.cfg.step_resolution_kg
        if self.landing:
            landing = self._landing_step(depth_m - target_depth_m, velocity_mps,
                                         net_buoyancy_kg, water_mass_kg, depth_m, res,
                                         limits, b_limits_kg, dt_s)
            if landing is not None:
                return landing
        b_new = self.planned_buoyancy_kg(
            depth_m - target_depth_m, velocity_mps, net_buoyancy_kg, res,
            self.max_buoyancy_kg(self.resolution_kg(depth_m, water_mass_kg, dt_s)))
        if b_new is None:
            return HoldCommand(0.0, water_mass_kg, 0.0)
        dm = min(max(b_new, b_limits_kg[0]), b_limits_kg[1]) - net_buoyancy_kg
        d = 1 if dm > 0.0 else -1
        if limits[d] <= 0.0 or abs(dm) < res:
            return HoldCommand(0.0, water_mass_kg, 0.0)
        self._idle_s = 0.0
        self.manoeuvres += 1
        return HoldCommand(0.0, water_mass_kg + dm, dm, step_kg=dm)

    def amend_step_kg(self, depth_m: float, velocity_mps: float, net_buoyancy_kg: float,
                      water_mass_kg: float, target_depth_m: float, dt_s: float,
                      b_limits_kg: tuple[float, float], coming_kg: float,
                      ahead_s: float = 0.0) -> float | None:
        """The mass of a step the driver holds back (vbs_control.step_ramp.StepLedger: the
        drain path's proof runs first), planned again as in 1 for the state when the
        proof's refill, which carries it, is half in: ``ahead_s`` [s] (the proof's drain
        still running) plus half the refill's pulse, at the present acceleration (eq.
        17-18), with the water the refill puts back (``coming_kg``) counted in; None: no
        stop to plan (the step stays as it was)."""
        b_now = net_buoyancy_kg + coming_kg
        tau = ahead_s + 0.5 * self.step_duration_s(coming_kg, depth_m, water_mass_kg) + dt_s
        a = self.model.acceleration_mps2(velocity_mps, net_buoyancy_kg)      # eq. 17
        w_end = velocity_mps + a * tau
        e_end = depth_m - target_depth_m + 0.5 * (velocity_mps + w_end) * tau  # eq. 18
        b_new = self.planned_buoyancy_kg(
            e_end, w_end, b_now, self.cfg.step_resolution_kg,
            self.max_buoyancy_kg(self.resolution_kg(depth_m, water_mass_kg, dt_s)))
        if b_new is None:
            return None
        return min(max(b_new, b_limits_kg[0]), b_limits_kg[1]) - b_now

    def _landing_step(self, error_m, velocity_mps, net_buoyancy_kg, water_mass_kg, depth_m,
                      res, limits, b_limits_kg, dt_s) -> HoldCommand | None:
        """The hold's first step after a braked approach (module docstring, 4): wait while
        the vehicle is still stopping, then the one step that ends the braking; None when
        the vehicle is not (any longer) braking to a stop (the planner takes over)."""
        m, c = self.model, self.cfg
        e, w, b = error_m, velocity_mps, net_buoyancy_kg
        e_stop = self.stop_error_m(e, w, b)
        if e_stop is None:
            self.landing = False
            return None
        if abs(e_stop) <= 0.5 * c.min_room_fraction * c.band_m:
            b_new = 0.0
        else:
            b_new = (-1.0 if e_stop > 0.0 else 1.0) * c.return_fraction * res
        dm = min(max(b_new, b_limits_kg[0]), b_limits_kg[1]) - b
        d = 1 if dm > 0.0 else -1
        if limits[d] <= 0.0 or abs(dm) < res:
            self.landing = False
            return None
        t_pulse = self.step_duration_s(dm, depth_m, water_mass_kg)
        a = m.acceleration_mps2(w, b)                                        # eq. 17
        if abs(w) > abs(a) * (0.5 * (t_pulse + dt_s) + c.step_latency_s):
            return HoldCommand(0.0, water_mass_kg, 0.0)   # still stopping: wait
        self.landing = False
        self._idle_s = 0.0
        self.manoeuvres += 1
        return HoldCommand(0.0, water_mass_kg + dm, dm, step_kg=dm)

    def _rate(self, direction: int, remaining_kg: float, depth_m: float, water_mass_kg: float,
              limit_kgps: float) -> float:
        """|rate| for a remaining mass: pumped in about servo_time_s, within the pump's
        9 V .. max range; what flows anyway through the open valve is the floor."""
        m = self.model
        q_min = max(m.min_rate_kgps(direction, depth_m, water_mass_kg),
                    m.passive_rate_kgps(direction, depth_m, water_mass_kg))
        want = max(remaining_kg, 0.0) / self.cfg.servo_time_s
        return min(max(want, q_min), max(limit_kgps, q_min))
