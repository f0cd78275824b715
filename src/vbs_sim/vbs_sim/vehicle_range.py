"""Range of a propelled vehicle (paper eq. 1-2, after Bradley et al. 2001).

    R = E U / (K_edc U^3 + P_h)          (eq. 1)
    K_edc = rho_f A_p C_D / 2            (eq. 2)  [W s^3/m^3]
Without hotel load R = E / (K_edc U^2) grows without bound as U -> 0. With a hotel load the
range peaks at U* = (P_h / (2 K_edc))^(1/3), where R_max = E / (3 K_edc U*^2).
"""
from __future__ import annotations

import numpy as np


def effective_drag_coefficient(density_kgpm3: float, projected_area_m2: float,
                               drag_coefficient: float) -> float:
    """Eq. 2: K_edc = rho_f A_p C_D / 2 [W s^3/m^3]."""
    return density_kgpm3 * projected_area_m2 * drag_coefficient / 2.0


def range_m(energy_j, velocity_mps, k_edc: float, hotel_load_w: float = 0.0):
    """Eq. 1 (numpy-broadcasting): R = E U / (K_edc U^3 + P_h) [m]."""
    u = np.asarray(velocity_mps, dtype=float)
    return np.asarray(energy_j, dtype=float) * u / (k_edc * u ** 3 + hotel_load_w)


def optimal_velocity_mps(k_edc: float, hotel_load_w: float) -> float:
    """dR/dU = 0: U* = (P_h / (2 K_edc))^(1/3) (0 without hotel load)."""
    return (hotel_load_w / (2.0 * k_edc)) ** (1.0 / 3.0)


def max_range_m(energy_j: float, k_edc: float, hotel_load_w: float) -> float:
    """R(U*) = E / (3 K_edc U*^2) for P_h > 0."""
    if hotel_load_w <= 0.0:
        return float("inf")
    u = optimal_velocity_mps(k_edc, hotel_load_w)
    return energy_j / (3.0 * k_edc * u * u)


def hotel_load_for_max_range_w(energy_j: float, k_edc: float, max_range: float) -> float:
    """The hotel load whose peak range (eq. 1) equals ``max_range`` [W]:
    U*^2 = E / (3 K_edc R_max), P_h = 2 K_edc U*^3."""
    u = np.sqrt(energy_j / (3.0 * k_edc * max_range))
    return float(2.0 * k_edc * u ** 3)


def k_edc_from_range(energy_j: float, velocity_mps: float, range_value_m: float) -> float:
    """Eq. 1 without hotel load solved for K_edc: the value a printed range implies."""
    return energy_j / (range_value_m * velocity_mps ** 2)
