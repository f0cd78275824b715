"""Heave dynamics of the VBS (paper eq. 13-18), depth z and heave velocity w positive down.

    (m + m_a) dw/dt = dB g - 1/2 C_D rho A_p |w| w          (eq. 15-17)
    dz/dt = w                                                (eq. 18)
    dB = m - rho V_sub(z)                                    (eq. 14, V_sub = V_di submerged)

Surface: z is the depth of the TOP of the hull. For z >= 0 the hull is submerged and
V_sub = V_di; for -H < z < 0 its top pierces the surface and V_sub = V_di (1 - f(-z/H)),
f the cap fraction of the equivalent ellipsoid of vertical extent H, so a light body floats
with a waterline (partial emergence reduces the displaced volume). The drag area is held at
A_p and m_a at its deep-water value near the surface. While the hull pierces the surface a
linear heave damping stands in for wave radiation (not in eq. 13; quadratic drag alone lets
a floating body bob for minutes): F_rad = -2 zeta sqrt(k (m + m_a)) w, k = rho g A_wp(z),
A_wp the waterplane area of the ellipsoid at its waterline (0 when submerged), zeta the
profile's ``hull.surface_damping_ratio``.
Optional sea floor at z_floor: the hull bottom (z + H) cannot pass it (inelastic contact).

Exact solution for constant dB from rest, submerged (used to verify the integrator):
    w_t = sqrt(2 dB g / (C_D rho A_p)),  tau = (m + m_a) w_t / (dB g)
    w(t) = w_t tanh(t / tau),  z(t) = z_0 + w_t tau ln cosh(t / tau)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vbs_sim.profile import VehicleProfile


def waterplane_fraction(h_over_height: float) -> float:
    """Waterplane area / largest horizontal section of an ellipsoid cut h below its top
    (h in units of its vertical extent): 1 - (1 - 2 s)^2 = 4 s (1 - s)."""
    s = h_over_height
    if s <= 0.0 or s >= 1.0:
        return 0.0
    return 4.0 * s * (1.0 - s)


def cap_fraction(h_over_height: float) -> float:
    """Volume fraction of an ellipsoid above a horizontal plane h below its top,
    h in units of its vertical extent H: s^2 (3 - 2 s) with s = h/H (any ellipsoid)."""
    s = h_over_height
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True)
class HeaveParams:
    """Coefficients of eq. 15-17 for one body."""
    mass_kg: float                 # m in (m + m_a); the plant passes the current total mass
    added_mass_kg: float           # m_a
    drag_coefficient: float        # C_D
    projected_area_m2: float       # A_p
    density_kgpm3: float           # rho_f
    gravity_mps2: float            # g
    displaced_volume_m3: float = 0.0   # V_di (for emergence); 0: no surface model
    vertical_extent_m: float = 0.0     # H

    @classmethod
    def from_profile(cls, profile: VehicleProfile, mass_kg: float | None = None) -> HeaveParams:
        return cls(mass_kg=profile.neutral_mass_kg if mass_kg is None else mass_kg,
                   added_mass_kg=profile.added_mass_kg,
                   drag_coefficient=profile.hull.drag_coefficient,
                   projected_area_m2=profile.hull.projected_area_m2,
                   density_kgpm3=profile.surface_density_kgpm3,
                   gravity_mps2=profile.sea.gravity_mps2,
                   displaced_volume_m3=profile.hull.displaced_volume_m3,
                   vertical_extent_m=profile.vertical_extent_m)

    @property
    def drag_factor_kgpm(self) -> float:
        """1/2 C_D rho A_p [kg/m]: drag force = this * |w| w (eq. 13)."""
        return 0.5 * self.drag_coefficient * self.density_kgpm3 * self.projected_area_m2

    @property
    def inertia_kg(self) -> float:
        return self.mass_kg + self.added_mass_kg


def eq17_acceleration_mps2(w_mps: float, delta_b_kg: float, gravity_mps2: float,
                           drag_factor_kgpm: float, inertia_kg: float) -> float:
    """Eq. 17: dw/dt = -C_D rho A_p |w| w / (2 (m + m_a)) + dB g / (m + m_a), from its three
    coefficients g, 1/2 C_D rho A_p and m + m_a. The one written form of eq. 17: the
    controller's model and estimator (vbs_control) call it; ``plant.py`` and ``batch.py``
    inline the same expression in their RK4 loops for speed."""
    return (delta_b_kg * gravity_mps2 - drag_factor_kgpm * abs(w_mps) * w_mps) / inertia_kg


def heave_acceleration_mps2(w_mps: float, delta_b_kg: float, p: HeaveParams) -> float:
    """Eq. 17 for the body ``p`` (submerged)."""
    return eq17_acceleration_mps2(w_mps, delta_b_kg, p.gravity_mps2, p.drag_factor_kgpm,
                                  p.inertia_kg)


def terminal_velocity_mps(delta_b_kg: float, p: HeaveParams) -> float:
    """Eq. 17 with dw/dt = 0: w_t = sign(dB) sqrt(2 |dB| g / (C_D rho A_p))."""
    w = math.sqrt(abs(delta_b_kg) * p.gravity_mps2 / p.drag_factor_kgpm)
    return math.copysign(w, delta_b_kg)


def time_constant_s(delta_b_kg: float, p: HeaveParams) -> float:
    """tau = (m + m_a) w_t / (dB g): time to reach tanh(1) = 76 % of w_t."""
    return p.inertia_kg * abs(terminal_velocity_mps(delta_b_kg, p)) / (
        abs(delta_b_kg) * p.gravity_mps2)


def exact_velocity_mps(t_s: float, delta_b_kg: float, p: HeaveParams) -> float:
    """w(t) from rest for constant dB (submerged)."""
    return terminal_velocity_mps(delta_b_kg, p) * math.tanh(t_s / time_constant_s(delta_b_kg, p))


def exact_depth_m(t_s: float, delta_b_kg: float, p: HeaveParams, z0_m: float = 0.0) -> float:
    """z(t) from rest for constant dB (submerged): z0 + w_t tau ln cosh(t/tau)."""
    w_t = terminal_velocity_mps(delta_b_kg, p)
    tau = time_constant_s(delta_b_kg, p)
    x = t_s / tau
    log_cosh = x + math.log1p(math.exp(-2.0 * x)) - math.log(2.0)   # overflow-free ln cosh
    return z0_m + w_t * tau * log_cosh


def exact_time_to_depth_s(depth_m: float, delta_b_kg: float, p: HeaveParams) -> float:
    """Inverse of exact_depth_m from z0 = 0: t = tau acosh(exp(z / (w_t tau)))."""
    w_t = abs(terminal_velocity_mps(delta_b_kg, p))
    tau = time_constant_s(delta_b_kg, p)
    y = depth_m / (w_t * tau)              # ln cosh(x) = y -> x = y + ln(1 + sqrt(1 - e^-2y))
    x = y + math.log(1.0 + math.sqrt(-math.expm1(-2.0 * y)))
    return tau * x


def submerged_volume_m3(depth_m: float, p: HeaveParams) -> float:
    """V_sub(z) with z the depth of the hull top: partial emergence when z < 0."""
    if depth_m >= 0.0 or p.vertical_extent_m <= 0.0:
        return p.displaced_volume_m3
    return p.displaced_volume_m3 * (1.0 - cap_fraction(-depth_m / p.vertical_extent_m))


def rk4_step(z_m: float, w_mps: float, dt_s: float, delta_b_kg: float,
             p: HeaveParams) -> tuple[float, float]:
    """One classical RK4 step of eq. 17-18 for a constant dB over the step (submerged)."""
    a1 = heave_acceleration_mps2(w_mps, delta_b_kg, p)
    w2 = w_mps + 0.5 * dt_s * a1
    a2 = heave_acceleration_mps2(w2, delta_b_kg, p)
    w3 = w_mps + 0.5 * dt_s * a2
    a3 = heave_acceleration_mps2(w3, delta_b_kg, p)
    w4 = w_mps + dt_s * a3
    a4 = heave_acceleration_mps2(w4, delta_b_kg, p)
    z_new = z_m + dt_s / 6.0 * (w_mps + 2.0 * w2 + 2.0 * w3 + w4)
    w_new = w_mps + dt_s / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return z_new, w_new


def simulate_constant_buoyancy(delta_b_kg: float, p: HeaveParams, t_end_s: float,
                               dt_s: float, z0_m: float = 0.0,
                               w0_mps: float = 0.0) -> tuple[list[float], list[float],
                                                             list[float]]:
    """Scalar RK4 of eq. 17-18 (submerged, constant dB): lists t, z, w (N+1 samples)."""
    n = int(round(t_end_s / dt_s))
    t, zs, ws = [0.0], [z0_m], [w0_mps]
    z, w = z0_m, w0_mps
    for k in range(1, n + 1):
        z, w = rk4_step(z, w, dt_s, delta_b_kg, p)
        t.append(k * dt_s)
        zs.append(z)
        ws.append(w)
    return t, zs, ws


def drag_power_w(w_mps: float, p: HeaveParams) -> float:
    """Power dissipated by drag, F_D |w| = 1/2 C_D rho A_p |w|^3 [W]."""
    return p.drag_factor_kgpm * abs(w_mps) ** 3
