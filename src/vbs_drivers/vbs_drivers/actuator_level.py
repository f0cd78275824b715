"""The actuator-level interface for stacks with their own depth loop (issue 12): the VBS as a
ballast actuator, in standard message types. No ROS in here.

Scale (piecewise linear in tank water mass, the driver's own estimate from the flow count):

    percent   0  = the tank's empty limit  (limits: tank_empty_water_mass_kg)
    percent  50  = neutral                 (the profile's neutral water mass, dB = 0)
    percent 100  = the tank's full limit   (limits: tank_full_water_mass_kg)

For the standalone VBS: 0 % = 0 kg, 50 % = 2.5 kg, 100 % = 5.0 kg of water (2 % = 0.1 kg),
dB from -2.5 to +2.5 kg. SMARC's SAM uses 0-100 with 50 neutral; Gazebo's BuoyancyEngine a
volume set-point: here the water mass set-point (kg). A command outside 0-100 % (or NaN)
is refused, never clipped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class BallastScale:
    empty_kg: float     # [kg] water at 0 %
    neutral_kg: float   # [kg] water at 50 %
    full_kg: float      # [kg] water at 100 %

    def __post_init__(self) -> None:
        if not self.empty_kg < self.neutral_kg < self.full_kg:
            raise ValueError(f"ballast scale needs empty < neutral < full water mass, got "
                             f"{self.empty_kg}, {self.neutral_kg}, {self.full_kg} kg")

    def check_percent(self, percent: float) -> str:
        """'' if ``percent`` is a valid command, else why not."""
        if not math.isfinite(percent) or not 0.0 <= percent <= 100.0:
            return f"ballast percent {percent!r} is outside [0, 100] %"
        return ""

    def percent_to_mass_kg(self, percent: float) -> float:
        if percent <= 50.0:
            return self.empty_kg + (self.neutral_kg - self.empty_kg) * percent / 50.0
        return self.neutral_kg + (self.full_kg - self.neutral_kg) * (percent - 50.0) / 50.0

    def mass_to_percent(self, water_mass_kg: float) -> float:
        """The feedback for a water mass (beyond the limits it extends the nearer segment)."""
        if water_mass_kg <= self.neutral_kg:
            return 50.0 * (water_mass_kg - self.empty_kg) / (self.neutral_kg - self.empty_kg)
        return 50.0 + 50.0 * (water_mass_kg - self.neutral_kg) / (self.full_kg
                                                                   - self.neutral_kg)
