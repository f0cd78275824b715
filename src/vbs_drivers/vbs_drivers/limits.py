"""The limits the ballast driver enforces: the vehicle's physics limits plus the allocator's
own tuning, as one typed, validated record.

Where the numbers come from (no number is invented here):
- the physics of the unit (pump 9-14 V and 6.8 bar, rated depth 60 m, tank capacity, sea water
  density, g, atmospheric pressure): ``vbs_sim.limits.VehicleLimits`` from the vehicle profile
  (paper section 4.2, Table 2), with their ranges;
- the driver's own choices (max rate command, valve settle time, deadband, target-mass
  tracking) from the profile's ``driver`` section, whose defaults are the ``limits.*`` entries
  of ``vbs_drivers/config/driver.yaml`` (one source of truth, documented there with ranges).
A profile's ``driver`` section may also override a physics field.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from importlib import resources
from typing import Any, ClassVar

import yaml
from vbs_sim.limits import LimitsError, VehicleLimits, vehicle_limit_values
from vbs_sim.profile import VehicleProfile

DRIVER_CONFIG = "driver.yaml"


@dataclass(frozen=True)
class DriverLimits(VehicleLimits):
    """VehicleLimits + the allocator's tuning (SI units); the allocator and interlocks use it."""

    max_rate_command_kg_s: float       # [kg/s] |rate| above this is a malformed command
    valve_settle_s: float              # [s] valve open -> pump start, pump stop -> valve close
    min_flow_deadband_fraction: float  # [-] below this fraction of the 9 V flow: pump off
    target_mass_tolerance_kg: float    # [kg] TARGET_MASS holds within this of the target
    target_mass_time_constant_s: float  # [s] TARGET_MASS rate = error / this (then clipped)

    # the tuning's (unit, low, high); the physics ranges are VehicleLimits'
    RANGES: ClassVar[dict[str, tuple[str, float, float]]] = {
        **VehicleLimits.RANGES,
        "max_rate_command_kg_s": ("kg/s", 1.0e-6, 100.0),
        "valve_settle_s": ("s", 0.0, 10.0),
        "min_flow_deadband_fraction": ("-", 0.0, 1.0),
        "target_mass_tolerance_kg": ("kg", 0.0, 10.0),
        "target_mass_time_constant_s": ("s", 1.0e-3, 1000.0),
    }
    KIND: ClassVar[str] = "driver limit"

    def with_overrides(self, overrides: Mapping[str, float]) -> DriverLimits:
        unknown = set(overrides) - set(self.RANGES)
        if unknown:
            raise LimitsError(f"unknown driver limit(s) {sorted(unknown)}; "
                              f"known: {sorted(self.RANGES)}")
        return replace(self, **{k: float(v) for k, v in overrides.items()})

    @classmethod
    def from_profile(cls, profile: VehicleProfile, overrides: Mapping[str, float] | None = None
                     ) -> DriverLimits:
        """Physics limits from a vbs_sim profile, driver choices from its ``driver`` section
        (falling back to driver.yaml's ``limits.*`` defaults), then ``overrides``."""
        known = cls.RANGES
        values: dict[str, float] = dict(default_driver_limits())  # driver choices
        values.update(vehicle_limit_values(profile))               # the unit's physics
        section = profile_driver_section(profile)                  # profile may override
        for key, value in section.items():
            if key not in known:
                raise LimitsError(f"profile driver.{key} is not a driver limit; "
                                  f"known: {sorted(known)}")
            values[key] = float(value)
        if overrides:
            values.update({k: float(v) for k, v in overrides.items()})
        missing = set(known) - set(values)
        if missing:
            raise LimitsError(f"driver limit(s) {sorted(missing)} not given by the profile "
                              "or driver.yaml")
        unknown = set(values) - set(known)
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
