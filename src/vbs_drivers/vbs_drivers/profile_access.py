"""The one place where the driver reads the vbs_sim vehicle profile (key names live here)."""
from __future__ import annotations

from typing import Any


def physics_limits(profile: Any) -> dict[str, float]:
    """DriverLimits fields that are physics of the unit (paper section 4.2, Table 2)."""
    rho = profile.surface_density_kgpm3
    return {
        "pump_min_voltage_v": profile.pump.min_voltage_v,
        "pump_max_voltage_v": profile.pump.max_voltage_v,
        "pump_max_pressure_pa": profile.limits.pump_max_pressure_pa,
        "rated_depth_m": profile.limits.rated_depth_m,
        "tank_capacity_kg": profile.tank.inner_volume_m3 * rho,
        "tank_empty_fill_fraction": profile.limits.min_fill_fraction,
        "tank_full_fill_fraction": profile.limits.max_fill_fraction,
        "water_density_kgpm3": rho,
        "gravity_mps2": profile.sea.gravity_mps2,
        "atmospheric_pressure_pa": profile.sea.atmospheric_pressure_pa,
    }


def pump_from_profile(profile: Any):
    """The vbs_sim pump model of the profile (its curve is what the allocator inverts)."""
    from vbs_sim.pump import Pump

    return Pump(profile.pump)


def initial_water_mass_kg(profile: Any) -> float:
    """The tank's water mass at start: the profile value, else the neutral water mass."""
    w0 = profile.tank.initial_water_mass_kg
    return profile.neutral_water_mass_kg if w0 is None else float(w0)
