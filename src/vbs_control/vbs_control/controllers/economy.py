"""Economy mode of the depth controller (a mixin of base.DepthController): the cruise's dB,
the coast with closed valves, and the start and brake as ONE mass step each.

Economy caps the reference's speed at ``economy_speed_mps`` and its dB at
ECONOMY_BUOYANCY_MARGIN x that cruise's (eq. 17 at rest: dB = k w^2 / g, less water moved,
eq. 19's dB smaller). Once the vehicle cruises near that speed, far from the braking curve,
the valves stay closed and the reference follows the vehicle (every correction at depth is
a pump run, and a fill past neutral a pump proof). With mass steps on and a brake step (the
cruise's dB + half its drag) no larger than the hold's own largest (~23 g at 60 m: cruises up
to ~0.06 m/s):
- the start is ONE timed mass step to the cruise's dB (the Uno times the pulse in ms,
  gram-level; 10.2 g at 0.05 m/s), valves closed while the vehicle speeds up to the cruise:
  rate trims near the surface overshot it by their 9 V flow's quantum (measured 0->60 m:
  five runs, +21 / -8 / +13.5 / -8.5 / +13.5 g, a cruise on 13.5 g at 57 mm/s whose brake
  then drained 19 g at 59 m, 41 J);
- the brake is ONE mass step sized from eq. 17 (vbs_control.brake_step), aimed 5 cm short of
  the target, valves closed until the hold.
"""
from __future__ import annotations

import math

from ..brake_step import lightness_to_stop_kg, stop_distance_m

# economy: the reference's |dB| cap over the cruise's own (room to accelerate and correct)
ECONOMY_BUOYANCY_MARGIN = 1.3
# economy coast: entered within ECONOMY_COAST_ENTER x the cruise speed and with the net
# buoyancy within ECONOMY_COAST_TRIM x the cruise's (the start's overfill is trimmed near
# the surface, where a drain is cheap), left outside ECONOMY_COAST_KEEP x the speed, or once
# the braking distance x ECONOMY_COAST_BRAKE_FACTOR plus ECONOMY_COAST_MARGIN_M reaches it
ECONOMY_COAST_ENTER = (0.7, 1.3)
ECONOMY_COAST_TRIM = (0.8, 1.1)
ECONOMY_COAST_KEEP = (0.4, 2.0)
ECONOMY_COAST_BRAKE_FACTOR = 1.5
ECONOMY_COAST_MARGIN_M = 1.0
# economy brake as ONE mass step (with mass steps, and a step the hold's own could be): sent
# where it leaves the vehicle this x its drag light and stops it at the target (brake_step).
# 0.5: it stops in (m + m_a) / 2k ln 3 = 0.52 m, about a goal's 0.5 m band, so the band is
# entered at the cruise speed (arrival unchanged), and with a drag model 20 % low (the dB
# estimate 20 % low) it still stops (0.13 m past 30 m; 0.25 would not, 0.21 m and creeping)
ECONOMY_STEP_LIGHTNESS = 0.5
# ... aimed this x the hold's band_m short of the target: the estimate's depth and speed at the
# send move the stop by a few cm (noise seed 3 at 59.5 m: 3 cm past), and a stop past the
# target costs the hold's landing a drain at depth (15 J at 60 m), one short a fill (the open
# valve: free)
ECONOMY_STEP_SHORT_BANDS = 0.5
# economy start as ONE mass step: the valves stay closed until the vehicle reaches the coast's
# entry speed, or for this x the time eq. 17 takes to get there on the step's dB
# (w = v tanh(t / tau), tau = (m + m_a) / (k v)), after which the normal law takes over
ECONOMY_START_TIMEOUT_FACTOR = 3.0


class EconomyMixin:
    """The economy parts of base.DepthController (module docstring); it provides ``model``,
    ``cfg``, ``hold``, ``reference`` and ``_t_last``."""

    economy = False

    def set_energy_mode(self, economy: bool) -> None:
        """Economy: the reference cruises at economy_speed_mps and never rides more net
        buoyancy than that cruise needs (k v^2 / g, eq. 17 at rest, x ECONOMY_BUOYANCY_MARGIN):
        it accelerates and brakes more gently, and the water moved, which the energy
        follows (eq. 19), is the least for that speed."""
        self.economy = bool(economy)
        v = self.cfg.economy_speed_mps
        self.reference.speed_cap_mps = v if economy else 0.0
        self.reference.buoyancy_cap_kg = (ECONOMY_BUOYANCY_MARGIN
                                          * self.model.buoyancy_for_velocity_kg(v)
                                          if economy else 0.0)

    def _reset_economy(self) -> None:
        self._coasting = False
        self._stepped = False                  # the economy brake step was sent ...
        self._step_kg, self._step_target_m = 0.0, math.nan   # ... of this mass, to this target
        self._starting = False                 # the start step was sent at ...
        self._start_t_s, self._start_target_m = math.nan, math.nan   # ... for this target
        self._start_wait_t_s, self._start_wait_target_m = math.nan, math.nan  # filter wait

    @property
    def economy_stepped(self) -> bool:
        """The ballast is held after an economy mass step (the start's, until the cruise; the
        brake's, until the hold): the loop repeats the step command, valves closed."""
        return self._stepped or self._starting

    def _db_known(self, estimate) -> bool:
        """The dB estimate can size a start step: its standard deviation within the hold's
        step_max_sd_kg, or the hull pinned at the surface (the bias frozen there, unobserved:
        its prior, not the count, is the ~0.5 kg sd; the count sizes the step)."""
        return bool(getattr(estimate, "pinned", False)) or math.sqrt(
            getattr(estimate, "net_buoyancy_var_kg2", 0.0)) <= self.hold.cfg.step_max_sd_kg

    def _coast(self, z: float, w: float, b: float, m_w: float, target: float,
               db_known: bool = True) -> bool:
        """Economy: True while the vehicle cruises towards the target near economy_speed_mps
        and the braking curve is still far (module docstring); hysteresis on the speed. After
        the start's mass step (``_start_step``) the valves stay closed until the cruise speed;
        after a brake of one mass step (``_brake_step``) until the vehicle is slow enough for
        the hold, has passed the target or the target moved."""
        if not self.economy:
            self._coasting = self._stepped = self._starting = False
            return False
        s = 1 if target > z else -1
        speed = s * w
        if self._stepped:
            self._stepped = target == self._step_target_m and (
                speed > self.hold.stoppable_speed_mps(z, m_w, self.cfg.period_s))
            return self._stepped
        v = self.cfg.economy_speed_mps
        if self._starting:
            self._starting = (target == self._start_target_m
                              and speed < ECONOMY_COAST_ENTER[0] * v
                              and self._t_last - self._start_t_s < self._start_timeout_s(v))
            if self._starting:
                return True
            # the step set the cruise's dB: coast on it (the estimate is not trimmed against)
            self._coasting = target == self._start_target_m and speed >= ECONOMY_COAST_ENTER[0] * v
        elif self._start_step(z, speed, b, m_w, target, db_known):
            return True
        lo, hi = ECONOMY_COAST_KEEP if self._coasting else ECONOMY_COAST_ENTER
        trimmed = self._coasting or (ECONOMY_COAST_TRIM[0] <= s * b / max(
            self.model.buoyancy_for_velocity_kg(v), 1e-9) <= ECONOMY_COAST_TRIM[1])
        cruising = trimmed and lo * v <= speed <= hi * v
        if cruising and self._brake_step(z, speed, b, m_w, target):
            self._coasting = not self._stepped
            return True
        brake = self.reference.braking_distance_m(z, speed, m_w, s)
        self._coasting = (cruising and abs(target - z)
                          > ECONOMY_COAST_BRAKE_FACTOR * brake + ECONOMY_COAST_MARGIN_M)
        return self._coasting

    def _step_allowed(self, target: float, m_w: float, step_kg: float) -> bool:
        """Mass steps on and a brake step of ``step_kg`` no larger than the hold's own largest
        at the target (``_brake_step``'s condition)."""
        largest = self.hold.max_buoyancy_kg(
            self.hold.resolution_kg(target, m_w, self.cfg.period_s))
        return self.hold.step_mode and step_kg <= largest

    def _start_timeout_s(self, v: float) -> float:
        """ECONOMY_START_TIMEOUT_FACTOR x the time eq. 17 takes from rest to the coast's entry
        speed on the cruise's dB: tau atanh(ECONOMY_COAST_ENTER[0]), tau = (m + m_a)/(k v)."""
        tau = self.model.inertia_kg / (self.model.drag_k_kgpm * max(v, 1e-6))
        return ECONOMY_START_TIMEOUT_FACTOR * tau * math.atanh(ECONOMY_COAST_ENTER[0])

    def _start_step(self, z: float, speed: float, b: float, m_w: float, target: float,
                    db_known: bool) -> bool:
        """The economy start as ONE mass step to the cruise's dB (k v^2 / g, eq. 17), once a
        target, from below the coast's entry speed, when the brake will be a step too
        (``_step_allowed``) and the leg is longer than speeding up (to ECONOMY_COAST_ENTER[0]
        x v: (m + m_a)/2k ln(1/(1 - 0.7^2))), the brake step's stop and the coast's margin.
        True: the step (``_step_kg``, sent once) is planned and the valves close, or the
        valves stay closed while the dB estimate cannot size it (``_db_known``: a goal right
        after the filter started at depth, whose first seconds at 30 m read -60 to +140 g),
        for at most the start's timeout."""
        m, v = self.model, self.cfg.economy_speed_mps
        s = 1 if target > z else -1
        cruise_kg = m.buoyancy_for_velocity_kg(v)
        if target == self._start_target_m or not self._step_allowed(
                target, m_w, (1.0 + ECONOMY_STEP_LIGHTNESS) * cruise_kg):
            return False
        speed_up_m = m.inertia_kg / (2.0 * m.drag_k_kgpm) * -math.log1p(
            -ECONOMY_COAST_ENTER[0] ** 2)
        if abs(target - z) <= (speed_up_m + stop_distance_m(m, ECONOMY_STEP_LIGHTNESS)
                               + ECONOMY_COAST_MARGIN_M):
            return False
        if not db_known:
            if self._start_wait_target_m != target:
                self._start_wait_target_m, self._start_wait_t_s = target, self._t_last
            return self._t_last - self._start_wait_t_s < self._start_timeout_s(v)
        if speed >= ECONOMY_COAST_ENTER[0] * v or s * b >= ECONOMY_COAST_TRIM[0] * cruise_kg:
            return False
        self._step_kg = s * cruise_kg - b
        self._starting, self._start_t_s, self._start_target_m = True, self._t_last, target
        return True

    def _brake_step(self, z: float, speed: float, b: float, m_w: float, target: float
                    ) -> bool:
        """The economy brake as ONE mass step (vbs_control.brake_step): with mass steps on and
        the step no larger than the hold's own largest (the cruise's dB + the lightness that
        stops it, ECONOMY_STEP_LIGHTNESS x the drag). True: the coast goes on to it; the
        step (``_step_kg``, sent once) is planned where it stops the vehicle at the target."""
        m, period = self.model, self.cfg.period_s
        s = 1 if target > z else -1
        drag_kg = m.buoyancy_for_velocity_kg(speed)
        largest = self.hold.max_buoyancy_kg(self.hold.resolution_kg(target, m_w, period))
        if not self.hold.step_mode or s * b + ECONOMY_STEP_LIGHTNESS * drag_kg > largest:
            return False
        size = s * b + ECONOMY_STEP_LIGHTNESS * drag_kg
        rate = max(m.min_rate_kgps(-s, z, m_w), m.passive_rate_kgps(-s, z, m_w), 1e-6)
        lead_m = speed * (period + 0.5 * size / rate)     # the command's period, half the pulse
        distance = abs(target - z) - lead_m - ECONOMY_STEP_SHORT_BANDS * self.hold.cfg.band_m
        if distance > stop_distance_m(m, ECONOMY_STEP_LIGHTNESS):
            return True
        eps = min(lightness_to_stop_kg(m, speed, distance), largest - s * b)
        self._step_kg, self._stepped, self._step_target_m = -s * (s * b + eps), True, target
        return True
