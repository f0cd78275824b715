"""Energy per depth change: buoyancy control (eq. 19) vs propeller (eq. 20).

    E_VBS  = dB g H_op                                           (eq. 19)
    E_prop = 0.5 rho w^2 C_D A_p H_op / eta_prop + E_0           (eq. 20)
Eq. 19 is the ideal pump work to expel a mass dB of water against the sea pressure at H_op
(rho g H_op * dB/rho). At the terminal velocity of dB, drag = dB g, so the first term of
eq. 20 is exactly dB g H_op / eta_prop: the saving 1 - E_VBS / E_prop is
1 - 1 / (1/eta_prop + E_0 / (dB g H_op)), which DEcreases with depth towards 1 - eta_prop.
"""
from __future__ import annotations

import numpy as np


def vbs_energy_j(delta_b_kg, depth_m, gravity_mps2: float = 9.81):
    """Eq. 19 [J] (numpy-broadcasting)."""
    return np.asarray(delta_b_kg, dtype=float) * gravity_mps2 * np.asarray(depth_m, dtype=float)


def propeller_energy_j(velocity_mps, depth_m, density_kgpm3: float, drag_coefficient: float,
                       projected_area_m2: float, efficiency: float, no_load_energy_j: float):
    """Eq. 20 [J] (numpy-broadcasting)."""
    w = np.asarray(velocity_mps, dtype=float)
    h = np.asarray(depth_m, dtype=float)
    return 0.5 * density_kgpm3 * w ** 2 * drag_coefficient * projected_area_m2 * h / efficiency \
        + no_load_energy_j


def saving_fraction(e_vbs_j, e_prop_j):
    """1 - E_VBS / E_prop."""
    return 1.0 - np.asarray(e_vbs_j, dtype=float) / np.asarray(e_prop_j, dtype=float)
