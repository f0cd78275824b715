"""Centre of gravity and static stability (paper eq. 12, section 4.3).

    z_CG = sum(m_i z_i) / sum(m_i)        (eq. 12), z positive DOWN from the geometric centre
The centre of buoyancy is the geometric centre (symmetric submerged body, paper), so the
body is statically stable when z_CG > 0 (CG below CB); the righting moment for a small heel
phi is m g BG sin(phi) with BG = z_CG.
"""
from __future__ import annotations

import math
from collections.abc import Iterable

from vbs_sim.profile_schema import StabilityComponent


def centre_of_gravity_m(components: Iterable[StabilityComponent]) -> float:
    """Eq. 12 [m below the geometric centre]."""
    comps = list(components)
    total = sum(c.mass_kg for c in comps)
    if total <= 0.0:
        raise ValueError("centre_of_gravity_m: total mass must be > 0")
    return sum(c.mass_kg * c.z_m for c in comps) / total


def total_mass_kg(components: Iterable[StabilityComponent]) -> float:
    return sum(c.mass_kg for c in components)


def is_statically_stable(z_cg_m: float, z_cb_m: float = 0.0) -> bool:
    """CG below CB (z down)."""
    return z_cg_m > z_cb_m


def righting_moment_nm(mass_kg: float, bg_m: float, heel_rad: float,
                       gravity_mps2: float = 9.81) -> float:
    """m g BG sin(phi) [N m], positive = restoring."""
    return mass_kg * gravity_mps2 * bg_m * math.sin(heel_rad)
