"""Thin-shell buckling of the ballast tank (paper eq. 5, after Pan & Cui 2010).

    P_cr = 2 E_m / sqrt(3 (1 - nu^2)) * (t / R_m)^2      (eq. 5, classical spherical shell)
The paper applies it to its hemispherical tank with t = 0.006 m, R_m = 0.156 m (Table 1).
Real shells buckle at a fraction of this (imperfection knock-down ~0.2-0.7): eq. 5 is an
upper bound, not an allowable pressure.
"""
from __future__ import annotations

import math


def critical_pressure_pa(elastic_modulus_pa: float, poisson_ratio: float, thickness_m: float,
                         mean_radius_m: float) -> float:
    """Eq. 5 [Pa]."""
    if not 0.0 <= poisson_ratio < 1.0:
        raise ValueError(f"poisson_ratio = {poisson_ratio}: allowed [0, 1)")
    return (2.0 * elastic_modulus_pa / math.sqrt(3.0 * (1.0 - poisson_ratio ** 2))
            * (thickness_m / mean_radius_m) ** 2)


def critical_depth_m(critical_pressure: float, density_kgpm3: float, gravity_mps2: float) -> float:
    """Depth of sea water whose gauge pressure equals P_cr [m]."""
    return critical_pressure / (density_kgpm3 * gravity_mps2)


def membrane_stress_pa(pressure_pa: float, thickness_m: float, mean_radius_m: float) -> float:
    """Membrane stress of a sphere under external pressure, sigma = p R_m / (2 t) [Pa]
    (to compare with the Table 1 compressive yield strength)."""
    return pressure_pa * mean_radius_m / (2.0 * thickness_m)


def shell_mass_kg(density_kgpm3: float, thickness_m: float, mean_radius_m: float,
                  hemisphere: bool = True) -> float:
    """Mass of a thin spherical (or hemispherical) shell [kg]."""
    area = 4.0 * math.pi * mean_radius_m ** 2 * (0.5 if hemisphere else 1.0)
    return density_kgpm3 * area * thickness_m
