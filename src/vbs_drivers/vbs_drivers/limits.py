"""The limits the ballast driver enforces: the vehicle's physics limits plus the allocator's
own tuning, as one typed, validated record.

Where the numbers come from (no number is invented here):
- the physics of the unit (pump 9-14 V and 6.8 bar, rated depth 60 m, tank capacity, sea water
  density, g, atmospheric pressure): ``vbs_sim.limits.VehicleLimits`` from the vehicle profile
  (paper section 4.2, Table 2), with their ranges;
- the driver's own choices (max rate command, valve settle time, deadband, target-mass
  tracking): ``AllocatorTuning``, whose fields state default, unit and range once (the driver
  node's ``limits.*`` parameters are these fields), overridden by the profile's ``driver``
  section. A profile's ``driver`` section may also override a physics field.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

from vbs_sim.limits import LimitsError, VehicleLimits, vehicle_limit_values
from vbs_sim.parameters import defaults, param, specs_of
from vbs_sim.profile import VehicleProfile


@dataclass(frozen=True, kw_only=True)
class AllocatorTuning:
    """The allocator's own choices (SI units); the driver node's ``limits.*`` parameters."""

    max_rate_command_kg_s: float = param(0.5, "kg/s", 1.0e-6, 100.0,
                                         doc="|rate| above this is refused as malformed")
    valve_settle_s: float = param(0.05, "s", 0.0, 10.0,
                                  doc="valve open -> pump start and pump stop -> valve close")
    min_flow_deadband_fraction: float = param(0.5, "-", 0.0, 1.0,
                                              doc="under this fraction of the 9 V flow the "
                                                  "pump stays off")
    target_mass_tolerance_kg: float = param(0.01, "kg", 0.0, 10.0,
                                            doc="TARGET_MASS holds within this of the target")
    target_mass_time_constant_s: float = param(2.0, "s", 1.0e-3, 1000.0,
                                               doc="TARGET_MASS rate = error / this, then "
                                                   "clipped")


@dataclass(frozen=True)
class DriverLimits(VehicleLimits, AllocatorTuning):
    """VehicleLimits + AllocatorTuning (SI units); the allocator and interlocks use it. Every
    field is checked against its range (``VehicleLimits.__post_init__``)."""

    KIND: ClassVar[str] = "driver limit"

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def with_overrides(self, overrides: Mapping[str, float]) -> DriverLimits:
        unknown = set(overrides) - set(self.names())
        if unknown:
            raise LimitsError(f"unknown driver limit(s) {sorted(unknown)}; "
                              f"known: {sorted(self.names())}")
        return replace(self, **{k: float(v) for k, v in overrides.items()})

    @classmethod
    def from_profile(cls, profile: VehicleProfile, overrides: Mapping[str, float] | None = None
                     ) -> DriverLimits:
        """Physics limits from a vbs_sim profile, driver choices from its ``driver`` section
        (falling back to AllocatorTuning's defaults), then ``overrides``."""
        known = cls.names()
        values: dict[str, float] = dict(default_tuning())           # driver choices
        values.update(vehicle_limit_values(profile))                # the unit's physics
        section = profile_driver_section(profile)                   # profile may override
        for key, value in section.items():
            if key not in known:
                raise LimitsError(f"profile driver.{key} is not a driver limit; "
                                  f"known: {sorted(known)}")
            values[key] = float(value)
        if overrides:
            values.update({k: float(v) for k, v in overrides.items()})
        unknown = set(values) - set(known)
        if unknown:
            raise LimitsError(f"unknown driver limit(s) {sorted(unknown)}")
        return cls(**values)


def default_tuning() -> dict[str, float]:
    """AllocatorTuning's defaults (driver choices, not physics), by field name."""
    return defaults(specs_of(AllocatorTuning))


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
        section = {f.name: getattr(section, f.name) for f in dataclasses.fields(section)}
    return dict(section)
