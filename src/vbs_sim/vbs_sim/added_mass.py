"""Added mass of a prolate ellipsoid (Lamb's k-factors, as in Fossen 1999/2011).

Prolate ellipsoid with semi-axes a (along its axis) > b = c, eccentricity
e = sqrt(1 - (b/a)^2), displaced mass m_d = 4/3 pi rho a b^2:
    alpha_0 = 2 (1 - e^2) / e^3 * (1/2 ln((1 + e)/(1 - e)) - e)
    beta_0  = 1/e^2 - (1 - e^2) / (2 e^3) * ln((1 + e)/(1 - e))
    k1 = alpha_0 / (2 - alpha_0)      (motion along the axis)
    k2 = beta_0 / (2 - beta_0)        (motion across the axis)
    m_a = k m_d
A sphere (e -> 0) gives k1 = k2 = 1/2. Which k applies to heave follows from the hull's
``axis_orientation``: vertical axis (the paper's short standalone VBS moving along its axis)
-> k1; horizontal axis (a level AUV moving in heave) -> k2.
"""
from __future__ import annotations

import math

from vbs_sim.profile_schema import HullParams

SPHERE_LIMIT_ECCENTRICITY = 1.0e-4   # below: series limit (avoid 0/0)


def eccentricity(length_m: float, diameter_m: float) -> float:
    if diameter_m > length_m:
        raise ValueError(f"diameter_m = {diameter_m} > length_m = {length_m}: not prolate "
                         "(the axis must be the longest dimension)")
    return math.sqrt(1.0 - (diameter_m / length_m) ** 2)


def lamb_k_factors(length_m: float, diameter_m: float) -> tuple[float, float]:
    """(k1 axial, k2 transverse) for a prolate ellipsoid of length 2a and diameter 2b."""
    e = eccentricity(length_m, diameter_m)
    if e < SPHERE_LIMIT_ECCENTRICITY:
        return 0.5, 0.5
    log_term = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e * e) / e ** 3 * (0.5 * log_term - e)
    beta0 = 1.0 / (e * e) - (1.0 - e * e) / (2.0 * e ** 3) * log_term
    return alpha0 / (2.0 - alpha0), beta0 / (2.0 - beta0)


def ellipsoid_volume_m3(length_m: float, diameter_m: float) -> float:
    """4/3 pi a b^2 = pi/6 L D^2."""
    return math.pi / 6.0 * length_m * diameter_m ** 2


def ellipsoid_added_mass_kg(length_m: float, diameter_m: float, density_kgpm3: float,
                            axial: bool) -> float:
    """m_a = k rho (4/3 pi a b^2) for motion along (axial) or across the axis."""
    k1, k2 = lamb_k_factors(length_m, diameter_m)
    k = k1 if axial else k2
    return k * density_kgpm3 * ellipsoid_volume_m3(length_m, diameter_m)


def heave_added_mass_kg(hull: HullParams, density_kgpm3: float) -> float:
    """Heave added mass of the profile's equivalent ellipsoid (axis orientation decides k)."""
    return ellipsoid_added_mass_kg(hull.ellipsoid_length_m, hull.ellipsoid_diameter_m,
                                   density_kgpm3, axial=hull.axis_orientation == "vertical")
