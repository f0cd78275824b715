"""The physical limit: minimum time to move between two depths and stop, and energy bounds.

Time-optimal move (Pontryagin for the chain dB' = u, w' = eq. 17, z' = w with a bounded
ballast rate and bounded tank content): the ballast rate is always at a limit, bang-bang
with at most two switches, plus a coast arc while the tank sits at its empty/full limit.
For a descent: fill at the maximum rate (until the tank is full: it then coasts), drain at
the maximum rate to brake, fill at the maximum rate to come back to neutral exactly when the
velocity reaches zero at the target (ascents mirror it). The three arc durations are found
by shooting: integrate the real model (heave eq. 17-18; the maximum rate of the hydraulic
circuit at full pump voltage against the sea / tank back-pressure, vbs_sim.pump/valves;
tank limits; no filling at or below the rated depth) and solve z(T) = target, w(T) = 0,
dB(T) = 0 with scipy least squares.

Energy references: eq. 19 (minimum hydraulic energy, E = dB g H_op) and eq. 20 (propeller
baseline, E = 0.5 rho w^2 C_D A_p H / eta + E_0), computed by vbs_sim.energy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from vbs_sim.energy import propeller_energy_j, vbs_energy_j

from .model import VehicleModel


@dataclass(frozen=True)
class BoundResult:
    """The time-optimal move; arrays sampled along the optimal trajectory."""

    time_s: float                 # minimum time to move and stop [s]
    arc_durations_s: tuple[float, float, float]   # (push, brake, trim) arcs [s]
    direction: int                # +1 descent, -1 ascent
    peak_buoyancy_kg: float       # largest |dB| on the way [kg]
    residual: tuple[float, float, float]  # z [m], w [m/s], dB [kg] errors at the end
    t_s: np.ndarray
    depth_m: np.ndarray
    velocity_mps: np.ndarray
    net_buoyancy_kg: np.ndarray
    rate_kg_s: np.ndarray


@dataclass(frozen=True)
class _Sim:
    model: VehicleModel
    dt_s: float

    def rate(self, direction: int, z: float, m_w: float) -> float:
        m = self.model
        if direction > 0:
            if m_w >= m.water_max_kg or z >= m.rated_depth_m:
                return 0.0
            return m.max_rate_exact_kgps(+1, z, m_w)
        if direction < 0:
            if m_w <= m.water_min_kg:
                return 0.0
            return -m.max_rate_exact_kgps(-1, z, m_w)
        return 0.0

    def run(self, y0, arcs: list[tuple[int, float]], record: bool = False):
        """Integrate (z, w, m_w) through arcs [(rate sign, duration)] with RK4."""
        m = self.model
        n_w = m.neutral_water_mass_kg
        z, w, mw = y0
        t = 0.0
        rec = [(t, z, w, mw - n_w, 0.0)] if record else None

        def f(z_, w_, mw_, sign):
            u = self.rate(sign, z_, mw_)
            return w_, m.acceleration_mps2(w_, mw_ - n_w), u

        for sign, duration in arcs:
            if duration <= 0.0:
                continue
            n = max(1, math.ceil(duration / self.dt_s))
            h = duration / n
            for _ in range(n):
                k1 = f(z, w, mw, sign)
                k2 = f(z + 0.5 * h * k1[0], w + 0.5 * h * k1[1], mw + 0.5 * h * k1[2], sign)
                k3 = f(z + 0.5 * h * k2[0], w + 0.5 * h * k2[1], mw + 0.5 * h * k2[2], sign)
                k4 = f(z + h * k3[0], w + h * k3[1], mw + h * k3[2], sign)
                z += h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                w += h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
                mw += h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
                mw = min(max(mw, m.water_min_kg), m.water_max_kg)
                t += h
                if rec is not None:
                    rec.append((t, z, w, mw - n_w, k1[2]))
        return (z, w, mw), rec


def min_time_between_depths(model: VehicleModel, start_depth_m: float, target_depth_m: float,
                            *, dt_s: float = 0.25, start_velocity_mps: float = 0.0,
                            start_buoyancy_kg: float = 0.0) -> BoundResult:
    """Minimum time to go from rest and neutral at start_depth_m to rest and neutral at
    target_depth_m (the time-optimal bang-bang ballast profile on ``model``); from a moving
    state with ``start_velocity_mps`` / ``start_buoyancy_kg`` (a goal that preempts another
    mid-travel) the same three arcs are shot from there.

    ``model`` should be the TRUE vehicle (the plant's profile), not a controller's model.
    dt_s: integration step of the shooting [s]; 0.25 s keeps the RK4 error of the arrival
    time far below 0.1 s (the heave time constant is > 1 s).
    """
    if start_depth_m < 0.0 or target_depth_m < 0.0:
        raise ValueError(f"min_time_between_depths: depths must be >= 0 m, got "
                         f"{start_depth_m} -> {target_depth_m}")
    distance = target_depth_m - start_depth_m
    if abs(distance) < 1e-9 and start_velocity_mps == 0.0 and start_buoyancy_kg == 0.0:
        empty = np.zeros(1)
        return BoundResult(0.0, (0.0, 0.0, 0.0), 0, 0.0, (0.0, 0.0, 0.0), empty,
                           empty + start_depth_m, empty, empty, empty)
    s = 1 if distance > 0 else -1
    sim = _Sim(model, dt_s)
    y0 = (float(start_depth_m), float(start_velocity_mps),
          model.neutral_water_mass_kg + float(start_buoyancy_kg))
    scale = np.array([1.0, 0.02, 0.01])   # [m, m/s, kg]: residuals of similar weight

    def arcs_of(p):
        return [(s, p[0]), (-s, p[1]), (s, p[2])]

    def residual(p):
        (z, w, mw), _ = sim.run(y0, arcs_of(p))
        return np.array([z - target_depth_m, w, mw - model.neutral_water_mass_kg]) / scale

    # initial guess from the reduced model w = sqrt(g dB / k) with one mean rate u0:
    # push and brake arcs of equal dB peak, covering the distance
    u0 = 0.5 * (model.max_rate_kgps(1, start_depth_m, y0[2])
                + model.max_rate_kgps(-1, target_depth_m, y0[2]))
    b_cap = 0.5 * (model.water_max_kg - model.water_min_kg)
    k, g = model.drag_k_kgpm, model.gravity_mps2
    # distance covered by a ramp up and down to b: 2 * (2/3) sqrt(g/k) b^1.5 / u0
    b_peak = min((abs(distance) * 3.0 * u0 / (4.0 * math.sqrt(g / k))) ** (2.0 / 3.0), b_cap)
    ramp = b_peak / u0
    cruise = max(0.0, abs(distance) - 2 * (2.0 / 3.0) * math.sqrt(g / k) * b_peak**1.5 / u0)
    cruise_t = cruise / math.sqrt(g * b_peak / k)
    lag = model.inertia_kg / (2.0 * k * math.sqrt(g * b_peak / k))
    guess = np.array([ramp + cruise_t, ramp + lag * u0 / max(u0, 1e-9), lag])
    best = None
    for factor in (1.0, 0.8, 1.25):
        sol = least_squares(residual, guess * factor, bounds=(0.0, np.inf), x_scale=10.0,
                            xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=400)
        if best is None or sol.cost < best.cost:
            best = sol
        if np.all(np.abs(sol.fun) < 1.0):
            break
    p = best.x
    (z, w, mw), rec = sim.run(y0, arcs_of(p), record=True)
    arr = np.array(rec)
    res = (z - target_depth_m, w, mw - model.neutral_water_mass_kg)
    if not (abs(res[0]) < 0.05 and abs(res[1]) < 0.01 and abs(res[2]) < 0.01):
        raise RuntimeError(f"min_time_between_depths: shooting did not converge for "
                           f"{start_depth_m} -> {target_depth_m} m (end errors z {res[0]:.3g} m,"
                           f" w {res[1]:.3g} m/s, dB {res[2]:.3g} kg)")
    return BoundResult(
        time_s=float(np.sum(p)), arc_durations_s=(float(p[0]), float(p[1]), float(p[2])),
        direction=s, peak_buoyancy_kg=float(np.max(np.abs(arr[:, 3]))),
        residual=tuple(float(r) for r in res), t_s=arr[:, 0], depth_m=arr[:, 1],
        velocity_mps=arr[:, 2], net_buoyancy_kg=arr[:, 3], rate_kg_s=arr[:, 4])


def min_time_to_reach_depth(model: VehicleModel, start_depth_m: float, depth_m: float,
                            *, dt_s: float = 0.1, t_max_s: float = 3600.0) -> float:
    """Minimum time to first REACH depth_m from rest and neutral at start_depth_m (no stop:
    push at the maximum rate until the tank limit). A strict lower bound of any arrival."""
    s = 1 if depth_m > start_depth_m else -1
    sim = _Sim(model, dt_s)
    z, w, mw = start_depth_m, 0.0, model.neutral_water_mass_kg
    t = 0.0
    while (depth_m - z) * s > 0.0:
        (z1, w1, mw1), _ = sim.run((z, w, mw), [(s, dt_s)])
        if (depth_m - z1) * s <= 0.0:   # interpolate the crossing inside the step
            return t + dt_s * (depth_m - z) / (z1 - z)
        z, w, mw = z1, w1, mw1
        t += dt_s
        if t > t_max_s:
            return math.inf
    return t


# -- energy references (vbs_sim.energy: the physics package's eq. 19 and eq. 20) -----------
def vbs_energy_eq19_j(delta_b_kg: float, operating_depth_m: float,
                      gravity_mps2: float = 9.81) -> float:
    """Eq. 19: E = dB g H_op, the minimum hydraulic energy of a buoyancy change dB at H_op."""
    return float(vbs_energy_j(abs(delta_b_kg), operating_depth_m, gravity_mps2))


def propeller_energy_eq20_j(velocity_mps: float, operating_depth_m: float, *,
                            density_kgpm3: float, drag_coefficient: float,
                            projected_area_m2: float, efficiency: float,
                            no_load_energy_j: float) -> float:
    """Eq. 20: E = 0.5 rho w^2 C_D A_p H_op / eta_prop + E_0 (propeller moving the body)."""
    return float(propeller_energy_j(velocity_mps, operating_depth_m, density_kgpm3,
                                    drag_coefficient, projected_area_m2, efficiency,
                                    no_load_energy_j))
