"""Vectorised heave simulation: many dives at once with numpy (design sweeps, benches).

The same eq. 13-18 RK4 as ``heave.py``/``plant.py`` for N independent bodies, each with its
own constant dB (and optionally its own C_D, A_p, m, m_a), the surface emergence model and an
optional floor. Arrays broadcast to shape (N,); results are (n_samples, N).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vbs_sim.profile import VehicleProfile


@dataclass(frozen=True)
class BatchParams:
    """Per-dive coefficients, arrays broadcastable to (N,)."""
    delta_b_kg: np.ndarray          # net buoyancy when submerged (eq. 14), + sinks
    mass_kg: np.ndarray             # m in (m + m_a)
    added_mass_kg: np.ndarray
    drag_coefficient: np.ndarray
    projected_area_m2: np.ndarray
    density_kgpm3: float
    gravity_mps2: float
    displaced_volume_m3: float = 0.0     # 0: no surface model (free water above z = 0)
    vertical_extent_m: float = 0.0
    floor_depth_m: float | None = None
    surface_damping_ratio: float = 0.0   # heave.py: wave-radiation stand-in at the surface

    @classmethod
    def from_profile(cls, profile: VehicleProfile, delta_b_kg, *, mass_kg=None,
                     drag_coefficient=None, projected_area_m2=None, added_mass_kg=None,
                     surface: bool = True) -> BatchParams:
        """Paper convention: m = the neutral mass rho V_di (Table 2) unless given."""
        db = np.atleast_1d(np.asarray(delta_b_kg, dtype=float))
        h = profile.hull

        def arr(value, default):
            return np.broadcast_to(np.asarray(default if value is None else value, float),
                                   db.shape).copy()

        return cls(delta_b_kg=db,
                   mass_kg=arr(mass_kg, profile.neutral_mass_kg),
                   added_mass_kg=arr(added_mass_kg, profile.added_mass_kg),
                   drag_coefficient=arr(drag_coefficient, h.drag_coefficient),
                   projected_area_m2=arr(projected_area_m2, h.projected_area_m2),
                   density_kgpm3=profile.surface_density_kgpm3,
                   gravity_mps2=profile.sea.gravity_mps2,
                   displaced_volume_m3=h.displaced_volume_m3 if surface else 0.0,
                   vertical_extent_m=profile.vertical_extent_m if surface else 0.0,
                   floor_depth_m=profile.sea.floor_depth_m,
                   surface_damping_ratio=h.surface_damping_ratio if surface else 0.0)


@dataclass(frozen=True)
class BatchResult:
    t_s: np.ndarray                 # (n_samples,)
    depth_m: np.ndarray             # (n_samples, N)
    velocity_mps: np.ndarray        # (n_samples, N)

    def time_to_depth_s(self, depth_m: float) -> np.ndarray:
        """First time each dive reaches ``depth_m`` (linear interpolation; nan if never)."""
        z = self.depth_m
        reached = z >= depth_m
        idx = np.argmax(reached, axis=0)
        out = np.full(z.shape[1], np.nan)
        ok = reached[idx, np.arange(z.shape[1])]
        i = idx[ok]
        cols = np.nonzero(ok)[0]
        first = i == 0
        out_ok = np.empty(i.shape)
        out_ok[first] = self.t_s[0]
        j = i[~first]
        c = cols[~first]
        z0, z1 = z[j - 1, c], z[j, c]
        frac = (depth_m - z0) / (z1 - z0)
        out_ok[~first] = self.t_s[j - 1] + frac * (self.t_s[j] - self.t_s[j - 1])
        out[cols] = out_ok
        return out


def _accel(z, w, p: BatchParams, drag_factor, inertia):
    """Eq. 17 on arrays (vbs_sim.heave.heave_acceleration_mps2, inlined for speed), plus the
    surface emergence and damping of heave.py."""
    force = p.delta_b_kg * p.gravity_mps2 - drag_factor * np.abs(w) * w          # eq. 15
    if p.vertical_extent_m > 0.0:
        s = np.clip(-z / p.vertical_extent_m, 0.0, 1.0)
        force = force + (p.density_kgpm3 * p.displaced_volume_m3 * s * s * (3.0 - 2.0 * s)
                         * p.gravity_mps2)                                        # emergence
        if p.surface_damping_ratio > 0.0:
            k = (p.density_kgpm3 * p.gravity_mps2 * 1.5 * p.displaced_volume_m3
                 / p.vertical_extent_m * 4.0 * s * (1.0 - s))
            force = force - 2.0 * p.surface_damping_ratio * np.sqrt(k * inertia) * w
    return force / inertia                                                        # eq. 17


def simulate_dives(p: BatchParams, t_end_s: float, dt_s: float, z0_m=0.0, w0_mps=0.0,
                   record_every: int = 1) -> BatchResult:
    """RK4 of eq. 17-18 for all dives; samples every ``record_every`` steps."""
    if not dt_s > 0.0 or not t_end_s > 0.0:
        raise ValueError(f"dt_s = {dt_s}, t_end_s = {t_end_s}: both must be > 0")
    n_steps = int(round(t_end_s / dt_s))
    shape = np.broadcast(p.delta_b_kg, p.mass_kg, p.drag_coefficient).shape
    z = np.broadcast_to(np.asarray(z0_m, float), shape).copy()
    w = np.broadcast_to(np.asarray(w0_mps, float), shape).copy()
    drag_factor = 0.5 * p.drag_coefficient * p.density_kgpm3 * p.projected_area_m2
    inertia = p.mass_kg + p.added_mass_kg
    n_rec = n_steps // record_every + 1
    zs = np.empty((n_rec,) + shape)
    ws = np.empty((n_rec,) + shape)
    zs[0], ws[0] = z, w
    h = dt_s
    floor_top = None if p.floor_depth_m is None else p.floor_depth_m - p.vertical_extent_m
    k = 0
    for step in range(1, n_steps + 1):
        a1 = _accel(z, w, p, drag_factor, inertia)
        w2 = w + 0.5 * h * a1
        a2 = _accel(z + 0.5 * h * w, w2, p, drag_factor, inertia)
        w3 = w + 0.5 * h * a2
        a3 = _accel(z + 0.5 * h * w2, w3, p, drag_factor, inertia)
        w4 = w + h * a3
        a4 = _accel(z + h * w3, w4, p, drag_factor, inertia)
        z = z + h / 6.0 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        w = w + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        if p.vertical_extent_m > 0.0:
            out = z < -p.vertical_extent_m
            if out.any():
                z[out] = -p.vertical_extent_m
                w[out] = np.maximum(w[out], 0.0)
        if floor_top is not None:
            hit = z > floor_top
            if hit.any():
                z[hit] = floor_top
                w[hit] = np.minimum(w[hit], 0.0)
        if step % record_every == 0:
            k += 1
            zs[k], ws[k] = z, w
    t = np.arange(n_rec) * dt_s * record_every
    return BatchResult(t_s=t, depth_m=zs[: k + 1], velocity_mps=ws[: k + 1])
