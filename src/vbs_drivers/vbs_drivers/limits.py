"""Hardware limits and allocator tuning of the ballast driver, as one typed, validated record.

Where the numbers come from (no number is invented here):
- the physics of the unit (pump 9-14 V and 6.8 bar, rated depth 60 m, tank capacity, sea water
  density, g, atmospheric pressure) from the vbs_sim vehicle profile (paper section 4.2, Table 2);
- the driver's own choices (fill-fraction limits, valve settle time, deadband, target-mass
  tracking) from the profile's ``driver`` section, whose defaults are the ``limits.*`` entries
  of ``vbs_drivers/config/driver.yaml`` (one source of truth, documented there with ranges).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from importlib import resources
from typing import Any

import yaml

DRIVER_CONFIG = "driver.yaml"


class LimitsError(ValueError):
    """A driver limit is missing or outside its allowed range; the message names it."""


# name -> (unit, low, high); inclusive bounds of what the driver accepts.
_RANGES: dict[str, tuple[str, float, float]] = {
    "pump_min_voltage_v": ("V", 0.0, 24.0),
    "pump_max_voltage_v": ("V", 0.0, 24.0),
    "pump_max_pressure_pa": ("Pa", 1.0e4, 1.0e7),
    "rated_depth_m": ("m", 0.1, 11000.0),
    "tank_capacity_kg": ("kg", 1.0e-3, 1.0e4),
    "tank_empty_fill_fraction": ("-", 0.0, 1.0),
    "tank_full_fill_fraction": ("-", 0.0, 1.0),
    "max_rate_command_kg_s": ("kg/s", 1.0e-6, 100.0),
    "valve_settle_s": ("s", 0.0, 10.0),
    "min_flow_deadband_fraction": ("-", 0.0, 1.0),
    "target_mass_tolerance_kg": ("kg", 0.0, 10.0),
    "target_mass_time_constant_s": ("s", 1.0e-3, 1000.0),
    "water_density_kgpm3": ("kg/m^3", 900.0, 1100.0),
    "gravity_mps2": ("m/s^2", 9.7, 9.9),
    "atmospheric_pressure_pa": ("Pa", 5.0e4, 1.5e5),
}


@dataclass(frozen=True)
class DriverLimits:
    """Limits the allocator and interlocks enforce (SI units)."""

    pump_min_voltage_v: float          # [V] lowest voltage the pump runs at (paper: 9 V)
    pump_max_voltage_v: float          # [V] highest voltage (paper: 14 V)
    pump_max_pressure_pa: float        # [Pa] head the pump may work against (paper: 6.8 bar)
    rated_depth_m: float               # [m] no filling (getting heavier) below this (paper: 60 m)
    tank_capacity_kg: float            # [kg] water mass of a completely full tank, rho*V_inner
    tank_empty_fill_fraction: float    # [-] draining stops at or below this fill fraction
    tank_full_fill_fraction: float     # [-] filling stops at or above (volumetric efficiency)
    max_rate_command_kg_s: float       # [kg/s] |rate| above this is a malformed command
    valve_settle_s: float              # [s] valve open -> pump start, pump stop -> valve close
    min_flow_deadband_fraction: float  # [-] below this fraction of the 9 V flow: pump off
    target_mass_tolerance_kg: float    # [kg] TARGET_MASS holds within this of the target
    target_mass_time_constant_s: float  # [s] TARGET_MASS rate = error / this (then clipped)
    water_density_kgpm3: float         # [kg/m^3] sea water density for mass <-> volume
    gravity_mps2: float                # [m/s^2]
    atmospheric_pressure_pa: float     # [Pa] absolute pressure at the surface

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            unit, lo, hi = _RANGES[f.name]
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise LimitsError(f"driver limit {f.name} [{unit}] must be a finite number, "
                                  f"got {value!r}")
            if not lo <= value <= hi:
                raise LimitsError(f"driver limit {f.name} = {value} {unit} is outside "
                                  f"[{lo}, {hi}] {unit}")
        if self.pump_min_voltage_v >= self.pump_max_voltage_v:
            raise LimitsError(f"driver limit pump_min_voltage_v ({self.pump_min_voltage_v} V) "
                              f"must be below pump_max_voltage_v ({self.pump_max_voltage_v} V)")
        if self.tank_empty_fill_fraction >= self.tank_full_fill_fraction:
            raise LimitsError("driver limit tank_empty_fill_fraction "
                              f"({self.tank_empty_fill_fraction}) must be below "
                              f"tank_full_fill_fraction ({self.tank_full_fill_fraction})")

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

    def with_overrides(self, overrides: Mapping[str, float]) -> DriverLimits:
        unknown = set(overrides) - set(_RANGES)
        if unknown:
            raise LimitsError(f"unknown driver limit(s) {sorted(unknown)}; "
                              f"known: {sorted(_RANGES)}")
        return replace(self, **{k: float(v) for k, v in overrides.items()})

    @classmethod
    def from_profile(cls, profile: Any, overrides: Mapping[str, float] | None = None
                     ) -> DriverLimits:
        """Physics limits from a vbs_sim profile, driver choices from its ``driver`` section
        (falling back to driver.yaml's ``limits.*`` defaults), then ``overrides``."""
        from vbs_drivers.profile_access import physics_limits  # the one place that knows keys

        values: dict[str, float] = dict(default_driver_limits())  # driver choices
        values.update(physics_limits(profile))                     # the unit's physics
        section = profile_driver_section(profile)                  # profile may override
        for key, value in section.items():
            if key not in _RANGES:
                raise LimitsError(f"profile driver.{key} is not a driver limit; "
                                  f"known: {sorted(_RANGES)}")
            values[key] = float(value)
        if overrides:
            values.update({k: float(v) for k, v in overrides.items()})
        missing = set(_RANGES) - set(values)
        if missing:
            raise LimitsError(f"driver limit(s) {sorted(missing)} not given by the profile "
                              "or driver.yaml")
        unknown = set(values) - set(_RANGES)
        if unknown:
            raise LimitsError(f"unknown driver limit(s) {sorted(unknown)}")
        return cls(**values)


def profile_driver_section(profile: Any) -> Mapping[str, float]:
    """The profile's optional ``driver`` section as a mapping ({} if absent)."""
    section = None
    if isinstance(profile, Mapping):
        section = profile.get("driver")
    else:
        try:
            section = profile["driver"]
        except (KeyError, TypeError, IndexError):
            section = getattr(profile, "driver", None)
    if section is None:
        return {}
    if not isinstance(section, Mapping):
        section = {f.name: getattr(section, f.name) for f in fields(section)}
    return dict(section)


def load_driver_config() -> dict[str, Any]:
    """The ros__parameters of the packaged driver.yaml as a flat dict (dotted names)."""
    text = resources.files("vbs_drivers").joinpath("config", DRIVER_CONFIG).read_text()
    doc = yaml.safe_load(text)
    try:
        params = doc["driver"]["ros__parameters"]
    except (KeyError, TypeError) as exc:
        raise LimitsError(f"{DRIVER_CONFIG} has no driver.ros__parameters section") from exc
    flat: dict[str, Any] = {}

    def _flatten(prefix: str, node: Mapping[str, Any]) -> None:
        for k, v in node.items():
            name = f"{prefix}{k}"
            if isinstance(v, Mapping):
                _flatten(name + ".", v)
            else:
                flat[name] = v

    _flatten("", params)
    return flat


def default_driver_limits() -> dict[str, float]:
    """The ``limits.*`` defaults of driver.yaml (driver choices, not physics)."""
    return {k.removeprefix("limits."): float(v) for k, v in load_driver_config().items()
            if k.startswith("limits.")}
