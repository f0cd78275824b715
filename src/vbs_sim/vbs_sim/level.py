"""Water volume from a float level sensor (paper eq. 6-7).

Eq. 6 is the volume of a spherical bowl of inner radius R_t filled to a level h above a
datum, minus the level-sensor rod (radius R_is, from height h_1) and the float (V_0):
    V_wa = pi [ -h^3/3 + (R_t - h_0) h^2 + (2 R_t h_0 - h_0^2) h ] - pi R_is^2 (h - h_1) - V_0
    h_0 = sqrt(R_t^2 - R_2^2)                                        (eq. 7)
It is the integral of pi (R_t^2 - (s - c)^2) ds from 0 to h with c = R_t - h_0 the height of
the sphere centre above the datum. NOTE: the paper prints the linear coefficient as
(2 R_t - h_0^2), which is dimensionally inconsistent (m vs m^2); the integral gives
(2 R_t h_0 - h_0^2), used here. With h_0 = 0 (R_2 = R_t) the datum is the bottom of the bowl
and eq. 6 reduces to the spherical cap pi h^2 (3 R_t - h) / 3.
"""
from __future__ import annotations

import math

from vbs_sim.profile_schema import LevelSensorParams


def datum_offset_m(tank_inner_radius_m: float, datum_radius_m: float) -> float:
    """Eq. 7: h_0 = sqrt(R_t^2 - R_2^2)."""
    if datum_radius_m > tank_inner_radius_m:
        raise ValueError(f"datum_radius_m = {datum_radius_m} exceeds tank_inner_radius_m = "
                         f"{tank_inner_radius_m}")
    return math.sqrt(tank_inner_radius_m ** 2 - datum_radius_m ** 2)


def bowl_volume_m3(level_m: float, tank_inner_radius_m: float, h0_m: float) -> float:
    """The bracket of eq. 6 times pi (corrected linear coefficient)."""
    h, r = level_m, tank_inner_radius_m
    return math.pi * (-h ** 3 / 3.0 + (r - h0_m) * h ** 2 + (2.0 * r * h0_m - h0_m ** 2) * h)


def water_volume_from_level_m3(level_m: float, p: LevelSensorParams) -> float:
    """Eq. 6: V_wa [m^3] at level h [m] (rod counted only above h_1)."""
    h0 = datum_offset_m(p.tank_inner_radius_m, p.datum_radius_m)
    rod = math.pi * p.rod_radius_m ** 2 * max(level_m - p.sensor_height_m, 0.0)
    return bowl_volume_m3(level_m, p.tank_inner_radius_m, h0) - rod - p.float_volume_m3


def level_from_water_volume_m(volume_m3: float, p: LevelSensorParams,
                              tol_m: float = 1.0e-9) -> float:
    """Inverse of eq. 6 by bisection on [0, R_t + h_0] (V_wa is monotonic in h there)."""
    h0 = datum_offset_m(p.tank_inner_radius_m, p.datum_radius_m)
    lo, hi = 0.0, p.tank_inner_radius_m + h0
    if volume_m3 > water_volume_from_level_m3(hi, p):
        raise ValueError(f"volume_m3 = {volume_m3} exceeds the bowl's volume")
    while hi - lo > tol_m:
        mid = 0.5 * (lo + hi)
        if water_volume_from_level_m3(mid, p) < volume_m3:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
