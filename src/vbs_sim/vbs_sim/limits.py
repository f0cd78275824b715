"""Operating limits that are physics of the vehicle, from its profile, as one validated record.

``VehicleLimits.from_profile(profile)``: the pump's voltage range (paper section 4.2: 9-14 V)
and the head it may work against (6.8 bar), the rated depth (60 m), the tank's capacity and
its empty/full fill fractions, the sea water density, g and the atmospheric pressure. The
driver's interlocks (``vbs_drivers.limits.DriverLimits`` adds the allocator's own tuning) and
the controller's model (``vbs_control.model.VehicleModel``) both take them from here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from vbs_sim.parameters import REQUIRED, ParameterError, check_fields, param
from vbs_sim.profile import VehicleProfile


class LimitsError(ParameterError):
    """A limit is missing or outside its allowed range; the message names it."""


@dataclass(frozen=True)
class VehicleLimits:
    """The vehicle's operating limits (SI units); each field's range stated once, here."""

    pump_min_voltage_v: float = param(REQUIRED, "V", 0.0, 24.0,
                                      doc="lowest voltage the pump runs at (paper: 9 V)")
    pump_max_voltage_v: float = param(REQUIRED, "V", 0.0, 24.0,
                                      doc="highest voltage (paper: 14 V)")
    pump_max_pressure_pa: float = param(REQUIRED, "Pa", 1.0e4, 1.0e7,
                                        doc="head the pump may work against (paper: 6.8 bar)")
    rated_depth_m: float = param(REQUIRED, "m", 0.1, 11000.0,
                                 doc="no filling (getting heavier) below this (paper: 60 m)")
    tank_capacity_kg: float = param(REQUIRED, "kg", 1.0e-3, 1.0e4,
                                    doc="water mass of a completely full tank, rho*V_inner")
    tank_empty_fill_fraction: float = param(REQUIRED, "-", 0.0, 1.0,
                                            doc="draining stops at or below this fill fraction")
    tank_full_fill_fraction: float = param(REQUIRED, "-", 0.0, 1.0,
                                           doc="filling stops at or above (volumetric "
                                               "efficiency)")
    water_density_kgpm3: float = param(REQUIRED, "kg/m^3", 900.0, 1100.0,
                                       doc="sea water density for mass <-> volume")
    gravity_mps2: float = param(REQUIRED, "m/s^2", 9.7, 9.9)
    atmospheric_pressure_pa: float = param(REQUIRED, "Pa", 5.0e4, 1.5e5,
                                           doc="absolute pressure at the surface")

    KIND: ClassVar[str] = "vehicle limit"   # how error messages name a field

    def __post_init__(self) -> None:
        try:
            check_fields(self)
        except ParameterError as exc:
            raise LimitsError(f"{self.KIND} {exc}") from None
        if self.pump_min_voltage_v >= self.pump_max_voltage_v:
            raise LimitsError(f"{self.KIND} pump_min_voltage_v ({self.pump_min_voltage_v} V) "
                              f"must be below pump_max_voltage_v ({self.pump_max_voltage_v} V)")
        if self.tank_empty_fill_fraction >= self.tank_full_fill_fraction:
            raise LimitsError(f"{self.KIND} tank_empty_fill_fraction "
                              f"({self.tank_empty_fill_fraction}) must be below "
                              f"tank_full_fill_fraction ({self.tank_full_fill_fraction})")

    @classmethod
    def from_profile(cls, profile: VehicleProfile) -> VehicleLimits:
        return cls(**vehicle_limit_values(profile))

    @property
    def tank_empty_water_mass_kg(self) -> float:
        return self.tank_empty_fill_fraction * self.tank_capacity_kg

    @property
    def tank_full_water_mass_kg(self) -> float:
        return self.tank_full_fill_fraction * self.tank_capacity_kg

    def depth_from_sea_pressure_m(self, sea_pressure_pa: float) -> float:
        """Eq. 11 with the gauge pressure: H = (P_abs - P_atm) / (rho g)."""
        return (sea_pressure_pa - self.atmospheric_pressure_pa) / (
            self.water_density_kgpm3 * self.gravity_mps2)


def vehicle_limit_values(profile: VehicleProfile) -> dict[str, float]:
    """The VehicleLimits fields of a profile (paper section 4.2, Table 2), unvalidated: the
    one place that knows which profile keys they come from."""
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
