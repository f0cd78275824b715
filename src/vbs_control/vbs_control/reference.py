"""Reference trajectory: a smooth, achievable depth / velocity / net-buoyancy path.

The reference is the nominal heave model (eq. 17-18) driven by a time-optimal-like law, so
it never asks for more than the hardware can do:
- its net buoyancy dB_r changes at most at a derated fraction of the pump's maximum rate
  at the present depth and tank content (pump curve vs back-pressure, vbs_sim.pump), so the
  ballast command is continuous (no step jumps in depth, velocity or dB);
- dB_r stays inside a derated fraction of the tank's empty..full range;
- it brakes on the braking curve of the reduced (quasi-steady) model: braking from the
  velocity v at a constant rate u_b covers d = 2 k v^3 / (3 u_b g) (integrate
  w = sqrt(g dB / k) while dB falls at u_b), i.e. v*(d) = (3 u_b g d / (2 k))^(1/3); u_b is
  the equivalent rate of braking from the present state with the depth- and tank-dependent
  derated rate (integrated along the way: draining is slow at depth), and the curve is
  evaluated one velocity-loop lag ahead;
- close to the target it is linear: a cascade depth -> velocity -> dB -> rate whose three
  poles are placed at -omega, omega = (g u_b / ((m + m_a) d_lin))^(1/3): the bandwidth at
  which a depth error of d_lin saturates the pump (triple-integrator jerk limit g u / M).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from vbs_sim.parameters import check_fields, param

from .model import VehicleModel

# a vehicle braking on this curve needs up to ~1.1 x the distance left (the reference's
# lag); one past 1.2 x (6 % faster) was pushed there by a force the estimate had not seen
PAST_CURVE_FACTOR = 1.2

@dataclass(frozen=True)
class ReferenceConfig:
    """Parameters of the reference trajectory (the node's ``reference.*``)."""

    rate_fraction: float = param(0.9, "-", 0.0, 1.0, lo_open=True,
                                 doc="share of the pump's max rate the reference uses")
    braking_fraction: float = param(0.8, "-", 0.0, 1.0, lo_open=True,
                                    doc="share of that rate the braking curve assumes")
    buoyancy_fraction: float = param(0.9, "-", 0.0, 1.0, lo_open=True,
                                     doc="share of the tank's dB range the reference uses")
    linear_distance_m: float = param(0.3, "m", 0.01, 20.0,
                                     doc="d_lin: depth error that saturates the reference's "
                                         "own loop")
    max_speed_mps: float = param(0.0, "m/s", 0.0, 5.0, doc="speed cap; 0 = only the dB limit")
    substeps: int = param(1, "-", 1, 50, doc="integration substeps per period")
    braking_steps: int = param(8, "-", 2, 200, doc="steps of the braking-distance integral")

    def __post_init__(self):
        check_fields(self, "reference.")


@dataclass(frozen=True)
class ReferencePoint:
    depth_m: float
    velocity_mps: float
    acceleration_mps2: float
    net_buoyancy_kg: float
    rate_kg_s: float              # d(dB_r)/dt: the ballast feed-forward [kg/s]
    jerk_mps3: float


def loop_bandwidth_radps(model: VehicleModel, rate_kgps: float, distance_m: float) -> float:
    """omega = (g u / ((m + m_a) d))^(1/3): a depth error d saturates the rate u when the
    triple-integrator loop z''' = g u / (m + m_a) has its three poles at -omega."""
    return (model.gravity_mps2 * rate_kgps / (model.inertia_kg * distance_m)) ** (1.0 / 3.0)


class ReferenceTrajectory:
    """Stateful reference generator; call ``step`` once per control period."""

    def __init__(self, model: VehicleModel, config: ReferenceConfig | None = None):
        self.model = model
        self.cfg = config or ReferenceConfig()
        # set by the controller: a speed cap of the energy mode [m/s] (0 = cfg.max_speed_mps)
        # and the admissible heaviness by depth (vbs_control.recovery; None = the tank only)
        self.speed_cap_mps = 0.0
        self.buoyancy_cap_kg = 0.0          # |dB| cap of the economy mode (0 = none) [kg]
        self.heavy_cap: Callable[[float], float] | None = None
        # the stopping-distance envelope's lightness by depth (light +; None = the tank only)
        self.light_cap: Callable[[float], float] | None = None
        self.reset(0.0)

    def reset(self, depth_m: float, velocity_mps: float = 0.0,
              net_buoyancy_kg: float = 0.0) -> None:
        self.z = float(depth_m)
        self.w = float(velocity_mps)
        self.b = float(net_buoyancy_kg)
        self.u = 0.0
        self._brake_rate = 0.0

    # -- limits -----------------------------------------------------------------------
    def rate_limits_kgps(self, depth_m: float, water_mass_kg: float) -> tuple[float, float]:
        """(max drain, max fill) the reference may use here [kg/s], both >= 0."""
        f = self.cfg.rate_fraction
        m = self.model
        fill = f * m.max_rate_kgps(+1, depth_m, water_mass_kg)
        if depth_m >= m.rated_depth_m:
            fill = 0.0
        drain = f * m.max_rate_kgps(-1, depth_m, water_mass_kg)
        return drain, fill

    def buoyancy_limits_kg(self, bias_kg: float) -> tuple[float, float]:
        lo, hi = self.model.buoyancy_limits_kg
        mid = 0.5 * (lo + hi)
        half = 0.5 * (hi - lo) * self.cfg.buoyancy_fraction
        return mid - half + bias_kg, mid + half + bias_kg

    def effective_braking_rate_kgps(self, depth_m: float, speed_mps: float,
                                    water_mass_kg: float, direction: int) -> float:
        """Constant braking rate equivalent to braking from here with the depth- and
        tank-dependent rate: the reduced model (w = sqrt(g dB / k)) is integrated while dB
        falls from k v^2 / g to 0 at the derated rate available along the way; the rate
        u_eff giving the same distance in d = 2 k v^3 / (3 u g) is returned [kg/s]."""
        m = self.model
        g, k = m.gravity_mps2, m.drag_k_kgpm
        brake_dir = -direction            # descending (+1) brakes by draining (-1)
        v = max(speed_mps, 0.0)
        b_v = k * v * v / g
        n = self.cfg.braking_steps
        z, mw = depth_m, water_mass_kg
        distance = 0.0
        db = b_v / n
        for i in range(n):
            b_mid = b_v * (1.0 - (i + 0.5) / n)   # >= 0 (b_v - (i + 0.5) db rounds below 0
                                                  # at a denormal speed: a complex sqrt)
            u = self.brake_rate_kgps(z, mw, brake_dir)
            if u <= 0.0:
                return 0.0
            dt = db / u
            dz = (g * b_mid / k) ** 0.5 * dt
            distance += dz
            z += direction * dz
            mw += brake_dir * db
        if distance <= 0.0:
            return self.brake_rate_kgps(depth_m, water_mass_kg, brake_dir)
        return 2.0 * k * v**3 / (3.0 * g * distance)

    def braking_distance_m(self, depth_m: float, speed_mps: float, water_mass_kg: float,
                           direction: int) -> float:
        """Distance braking from ``speed_mps`` (towards ``direction``) covers on the braking
        curve: d = 2 k v^3 / (3 u_b g) with the equivalent rate above [m] (inf: no rate)."""
        m = self.model
        v = max(speed_mps, 0.0)
        u_b = self.effective_braking_rate_kgps(depth_m, v, water_mass_kg, direction)
        if u_b <= 0.0:
            return math.inf
        return 2.0 * m.drag_k_kgpm * v**3 / (3.0 * u_b * m.gravity_mps2)

    def brake_rate_kgps(self, depth_m: float, water_mass_kg: float, brake_dir: int) -> float:
        """The braking rate here [kg/s]: the derated fill (brake_dir +1) or drain (-1)."""
        # filling is forbidden below the rated depth: an ascent brakes (fills) above it
        z = min(depth_m, self.model.rated_depth_m - 0.01) if brake_dir > 0 else depth_m
        drain, fill = self.rate_limits_kgps(z, water_mass_kg)
        return (fill if brake_dir > 0 else drain) * self.cfg.braking_fraction

    # -- the law ----------------------------------------------------------------------
    def past_braking_curve(self, depth_m: float, velocity_mps: float, water_mass_kg: float,
                           target_m: float, min_distance_m: float = 0.0) -> int:
        """+1 (-1): descending (ascending) towards target_m, more than min_distance_m away,
        at a speed whose braking distance at the braking rate is PAST_CURVE_FACTOR x the
        distance left (brake now: controllers/base.py); 0: not."""
        to_go = target_m - depth_m
        if velocity_mps * to_go <= 0.0 or abs(to_go) <= min_distance_m:
            return 0
        s = 1 if to_go > 0.0 else -1
        d = self.braking_distance_m(depth_m, abs(velocity_mps), water_mass_kg, s)
        return s if d >= PAST_CURVE_FACTOR * abs(to_go) else 0

    def stopping_depth_m(self, depth_m: float, velocity_mps: float, net_buoyancy_kg: float,
                         water_mass_kg: float, limits_m: tuple[float, float],
                         dt_s: float = 0.1, max_time_s: float = 600.0) -> float:
        """Depth where braking from this state stops [m], within limits_m (lo, hi): eq.
        17-18 with the net buoyancy moved against the motion at the braking rate (drain to
        stop a descent, fill to stop an ascent) until the velocity changes sign. At rest:
        the present depth."""
        m = self.model
        z, w, b, mw = depth_m, velocity_mps, net_buoyancy_kg, water_mass_kg
        s = 1.0 if w > 0.0 else -1.0
        lo, hi = limits_m
        t = 0.0
        while w * s > 0.0 and t < max_time_s:
            u = self.brake_rate_kgps(z, mw, -int(s))
            b -= s * u * dt_s
            mw -= s * u * dt_s
            w += m.acceleration_mps2(w, b) * dt_s
            z += w * dt_s
            t += dt_s
            if z <= lo and s < 0.0:
                break
        return min(max(z, lo), hi)

    def velocity_command_mps(self, error_m: float, omega: float, b_max_kg: float,
                             lag_s: float = 0.0) -> float:
        """Velocity towards the target for a signed depth error (target - depth).

        lag_s: lag of the velocity loop; the braking curve is evaluated at the depth the
        vehicle will have reached by then, so that it brakes on time.
        """
        m = self.model
        s = 1.0 if error_m > 0.0 else -1.0
        d = abs(error_m)
        u_b = self._brake_rate
        d_pred = max(d - s * self.w * lag_s, 0.0)
        v_curve = (3.0 * u_b * m.gravity_mps2 * d_pred / (2.0 * m.drag_k_kgpm)) ** (1.0 / 3.0)
        v_lin = omega / 3.0 * d
        v_max = m.terminal_velocity_mps(b_max_kg)
        cap = self.speed_cap_mps or self.cfg.max_speed_mps
        if cap > 0.0:
            v_max = min(v_max, cap)
        return s * min(v_curve, v_lin, v_max)

    def step(self, dt_s: float, target_depth_m: float, bias_kg: float = 0.0) -> ReferencePoint:
        """Advance the reference by dt_s towards target_depth_m.

        bias_kg is the estimator's buoyancy bias: the tank limits in dB move with it.
        """
        m = self.model
        n_sub = int(self.cfg.substeps)
        h = dt_s / n_sub
        b_lo, b_hi = self.buoyancy_limits_kg(bias_kg)
        g = m.gravity_mps2
        inertia = m.inertia_kg
        k = m.drag_k_kgpm
        if self.buoyancy_cap_kg > 0.0:       # economy: only the cruise's dB, no more water
            b_lo, b_hi = max(b_lo, -self.buoyancy_cap_kg), min(b_hi, self.buoyancy_cap_kg)
        b_hi_tank, b_lo_tank = b_hi, b_lo
        for _ in range(n_sub):
            if self.heavy_cap is not None:   # no heavier than a drain can still undo here
                b_hi = min(b_hi_tank, max(self.heavy_cap(self.z), 0.0))
            if self.light_cap is not None:   # no lighter than a fill stops within the envelope
                b_lo = max(b_lo_tank, -max(self.light_cap(self.z), 0.0))
            water = self.b - bias_kg + m.neutral_water_mass_kg
            drain, fill = self.rate_limits_kgps(self.z, water)
            direction = 1 if target_depth_m >= self.z else -1
            self._brake_rate = self.effective_braking_rate_kgps(
                self.z, direction * self.w, water, direction)
            u_ref = self._brake_rate or max(drain, fill)
            omega = loop_bandwidth_radps(m, max(u_ref, 1e-6), self.cfg.linear_distance_m)
            b_room = b_hi if direction > 0 else -b_lo
            lag_s = 1.0 / (omega + 2.0 * k * abs(self.w) / inertia)   # velocity-loop pole
            v_cmd = self.velocity_command_mps(target_depth_m - self.z, omega, max(b_room, 0.0),
                                              lag_s)
            # velocity loop (pole omega) with the steady-state drag feed-forward
            b_cmd = k * abs(v_cmd) * v_cmd / g + inertia / g * omega * (v_cmd - self.w)
            b_cmd = min(max(b_cmd, b_lo), b_hi)
            # buoyancy loop (pole 3 omega), rate limited
            u = 3.0 * omega * (b_cmd - self.b)
            u = min(max(u, -drain), fill)
            self._integrate(h, u)
            self.u = u
        a = m.acceleration_mps2(self.w, self.b)
        jerk = (g * self.u - 2.0 * k * abs(self.w) * a) / inertia
        return ReferencePoint(self.z, self.w, a, self.b, self.u, jerk)

    def _integrate(self, h: float, u: float) -> None:
        """RK4 of eq. 17-18 with dB rising linearly at u over the substep."""
        m = self.model
        z, w, b = self.z, self.w, self.b

        def acc(w_, b_):
            return m.acceleration_mps2(w_, b_)

        k1z, k1w = w, acc(w, b)
        k2z, k2w = w + 0.5 * h * k1w, acc(w + 0.5 * h * k1w, b + 0.5 * h * u)
        k3z, k3w = w + 0.5 * h * k2w, acc(w + 0.5 * h * k2w, b + 0.5 * h * u)
        k4z, k4w = w + h * k3w, acc(w + h * k3w, b + h * u)
        self.z = z + h / 6.0 * (k1z + 2 * k2z + 2 * k3z + k4z)
        self.w = w + h / 6.0 * (k1w + 2 * k2w + 2 * k3w + k4w)
        self.b = b + h * u
        if self.z < 0.0:  # the reference never asks to fly out of the water
            self.z = 0.0
            self.w = max(self.w, 0.0)
