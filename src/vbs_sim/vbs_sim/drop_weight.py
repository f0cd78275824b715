"""The drop weight: what its release does to the vehicle (eq. 13-18), and whether it is big
enough. The last way up when the drain path is dead or the sea floods the tank faster than
the pump drains it (README, "The fault matrix"; ArduPilot issue 32542).

While attached the weight is part of ``hull.dry_mass_kg`` and ``hull.displaced_volume_m3``
(profile section ``drop_weight``: ``mass_kg``, ``volume_m3``), so the trim and every result
without a release are those of the vehicle as before. A release takes them out:

    m_dry' = m_dry - m_dw                           (eq. 14-16: mass and inertia m + m_a)
    V_di'  = V_di - V_dw                            (eq. 14: buoyancy rho V_sub)
    dB'    = dB - (m_dw - rho V_dw)                 (eq. 14: lighter by the weight's net)

Sizing (`flooded_margin_kg`): released, with the tank flooded to its physical limit (every
litre but the numerical air floor: a fill valve stuck open at any depth), at the densest
water down to the transducer's ``limits.sensor_max_depth_m`` (the deepest the vehicle can
know it is), the vehicle must still be light: margin = -dB' > 0 [kg]. Hull compression is
not modelled (the paper's hull is not rated below 60 m either).
"""
from __future__ import annotations

from vbs_sim.profile import VehicleProfile
from vbs_sim.seawater import SeaWater
from vbs_sim.tank import BallastTank


def net_weight_kg(profile: VehicleProfile, density_kgpm3: float | None = None) -> float:
    """[kg] m_dw - rho V_dw: how much lighter a release makes the vehicle (eq. 14)."""
    rho = profile.surface_density_kgpm3 if density_kgpm3 is None else density_kgpm3
    dw = profile.drop_weight
    return dw.mass_kg - rho * dw.volume_m3


def released_net_buoyancy_kg(profile: VehicleProfile, water_mass_kg: float,
                             density_kgpm3: float) -> float:
    """[kg] dB' of the submerged vehicle after the release with this tank water (eq. 14)."""
    h, dw = profile.hull, profile.drop_weight
    return ((h.dry_mass_kg - dw.mass_kg) + water_mass_kg
            - density_kgpm3 * (h.displaced_volume_m3 - dw.volume_m3))


def flooded_margin_kg(profile: VehicleProfile) -> float:
    """[kg] -dB' with the tank flooded, in the densest water to the sensor's maximum depth
    (> 0: the released vehicle rises whatever floods the tank)."""
    sea = SeaWater(profile.sea)
    depth = profile.limits.sensor_max_depth_m
    rho = max(sea.density_kgpm3(0.0), sea.density_kgpm3(depth))
    flooded = BallastTank.from_params(profile.tank).max_water_volume_m3 * rho
    return -released_net_buoyancy_kg(profile, flooded, rho)
