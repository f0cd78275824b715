"""Depth hold: put the tank at the water mass that makes the vehicle neutral, valves closed.

Physics (eq. 14-17): with the valves closed the water mass is constant, and the hull and the
air-cushion tank are passive: the model has no compressibility (constant V_di, constant
density), so a closed tank at the neutral water mass holds depth for ever, and a mass error
dm only makes the vehicle drift with the acceleration g dm / (m + m_a) (drag is quadratic:
it does not damp a slow drift). Holding is therefore a question of ballast MASS, not of a
ballast RATE: the regulator computes the net buoyancy that brings the depth error to rest
and moves the tank to it in a few short pulses, then closes the valves.

1. Wanted net buoyancy (a PD on the double integrator z'' = g dB / (m + m_a), eq. 17 at w ~ 0;
   the estimator's buoyancy bias is the "integral": no integrator to wind up):
       dB* = dB_r - (m + m_a) / g (omega_h^2 (z - z_r) + 2 zeta omega_h (w - w_r))
   (z_r, w_r, dB_r) from the reference trajectory, which settles on the setpoint.
2. Mass error dm = dB* - dB_est [kg] (+ = the tank must take water).
3. Quantised mass servo: the actuator moves water in quanta q (vbs_control.model
   pulse_quantum_kg: at 60 m one fill pulse passes ~20 g through the open valve, one drain
   period ~1.1 g at the pump's 9 V flow) and the flow sensor sees it in pulses of p (~2.3 g).
   A pulse starts when |dm| > start_fraction q + p (a pulse smaller than that would not
   reduce the error, or would not be seen), runs while one more period brings the tank
   closer (accounting for the flow that still passes while the valve closes) and stops.
4. Bandwidth from the actuator, not from hand tuning: a mass resolution r = max(drain
   quantum, p) must correspond to a depth error of ``depth_resolution_m``:
       omega_h = sqrt(g r / ((m + m_a) depth_resolution_m))
   (a stiffer loop would pulse on sensor noise, a softer one would hold less tightly).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .model import HeaveModel


@dataclass(frozen=True)
class HoldConfig:
    """Parameters of the hold regulator (units in the names; ranges in controller.yaml)."""

    depth_resolution_m: float = 0.05    # [m] depth error one mass resolution step corrects
    damping_ratio: float = 1.0          # [-] of the two poles of the hold loop
    start_fraction: float = 0.5         # [-] a pulse starts beyond this x its quantum (+ p)
    servo_time_s: float = 1.0           # [s] a mass error is pumped in about this time
    exit_error_m: float = 1.0           # [m] back to transit beyond this depth error

    def __post_init__(self):
        checks = (("depth_resolution_m", 1e-3, 5.0), ("damping_ratio", 0.1, 5.0),
                  ("start_fraction", 0.0, 5.0), ("servo_time_s", 0.01, 60.0),
                  ("exit_error_m", 0.05, 100.0))
        for name, lo, hi in checks:
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ValueError(f"hold: '{name}' = {v} outside [{lo}, {hi}]")


@dataclass(frozen=True)
class HoldCommand:
    rate_kg_s: float              # ballast rate to request now, + fills [kg/s]
    target_water_mass_kg: float   # water mass the regulator wants in the tank [kg]
    mass_error_kg: float          # dB* - dB_est [kg]


class HoldRegulator:
    """Stateful: remembers the direction of the pulse in progress."""

    def __init__(self, model: HeaveModel, config: HoldConfig | None = None):
        self.model = model
        self.cfg = config or HoldConfig()
        self.reset()

    def reset(self) -> None:
        self._dir = 0          # pulse in progress: +1 fill, -1 drain, 0 valves closed

    @property
    def pulsing(self) -> int:
        return self._dir

    def bandwidth_radps(self, depth_m: float, water_mass_kg: float, period_s: float) -> float:
        """omega_h = sqrt(g r / ((m + m_a) depth_resolution_m)) (module docstring, 4)."""
        m = self.model
        r = max(m.pulse_quantum_kg(-1, depth_m, water_mass_kg, period_s), m.flow_pulse_mass_kg)
        return math.sqrt(m.gravity_mps2 * r / (m.inertia_kg * self.cfg.depth_resolution_m))

    def update(self, dt_s: float, depth_m: float, velocity_mps: float, net_buoyancy_kg: float,
               water_mass_kg: float, ref_depth_m: float, ref_velocity_mps: float,
               ref_net_buoyancy_kg: float, drain_max_kgps: float, fill_max_kgps: float,
               b_limits_kg: tuple[float, float]) -> HoldCommand:
        m, c = self.model, self.cfg
        g, inertia = m.gravity_mps2, m.inertia_kg
        omega = self.bandwidth_radps(depth_m, water_mass_kg, dt_s)
        # 1. wanted net buoyancy: PD on the double integrator (eq. 17 at w ~ 0)
        b_star = ref_net_buoyancy_kg - inertia / g * (
            omega * omega * (depth_m - ref_depth_m)
            + 2.0 * c.damping_ratio * omega * (velocity_mps - ref_velocity_mps))
        b_star = min(max(b_star, b_limits_kg[0]), b_limits_kg[1])
        dm = b_star - net_buoyancy_kg                                  # 2. mass error
        target = water_mass_kg + dm
        limits = {1: fill_max_kgps, -1: drain_max_kgps}
        # 3. quantised servo
        if self._dir != 0:
            d = self._dir
            committed = m.passive_rate_kgps(d, depth_m, water_mass_kg) * dt_s
            rate = self._rate(d, d * dm - committed, depth_m, water_mass_kg, limits[d])
            if limits[d] <= 0.0 or d * dm - committed <= 0.5 * rate * dt_s:
                self._dir = 0
        if self._dir == 0:
            p = m.flow_pulse_mass_kg
            for d in (1, -1):
                q = m.pulse_quantum_kg(d, depth_m, water_mass_kg, dt_s)
                if limits[d] > 0.0 and d * dm > c.start_fraction * q + p:
                    self._dir = d
        if self._dir == 0:
            return HoldCommand(0.0, target, dm)
        d = self._dir
        committed = m.passive_rate_kgps(d, depth_m, water_mass_kg) * dt_s
        rate = self._rate(d, d * dm - committed, depth_m, water_mass_kg, limits[d])
        return HoldCommand(d * rate, target, dm)

    def _rate(self, direction: int, remaining_kg: float, depth_m: float, water_mass_kg: float,
              limit_kgps: float) -> float:
        """|rate| for a remaining mass: pumped in about servo_time_s, within the pump's
        9 V .. max range; what flows anyway through the open valve is the floor."""
        m = self.model
        q_min = max(m.min_rate_kgps(direction, depth_m, water_mass_kg),
                    m.passive_rate_kgps(direction, depth_m, water_mass_kg))
        want = max(remaining_kg, 0.0) / self.cfg.servo_time_s
        return min(max(want, q_min), max(limit_kgps, q_min))
