"""Disturbances of the plant: what the sea does that the vehicle's model does not know.

``Plant(profile, ..., disturbance=d)`` asks ``d`` in every evaluation of its derivatives:
- ``density_kgpm3(t_s, depth_m, nominal_kgpm3)``: the sea water density at the hull, given the
  sea model's value (it acts on the buoyancy, the drag and the inflowing water, eq. 13-17);
- ``force_n(t_s, depth_m, velocity_mps)``: an external vertical force on the hull [N], + down
  (a current, a tether), added to eq. 15.
``t_s`` is the plant time at the start of the step: like the actuator command, a disturbance
is held over the RK4 stages of one step. The base class is the calm sea (no disturbance);
subclass it and override what you need.
"""
from __future__ import annotations


class Disturbance:
    """No disturbance: the nominal density, no external force."""

    def density_kgpm3(self, t_s: float, depth_m: float, nominal_kgpm3: float) -> float:
        """Sea water density at the hull [kg/m^3] at plant time ``t_s``."""
        return nominal_kgpm3

    def force_n(self, t_s: float, depth_m: float, velocity_mps: float) -> float:
        """External vertical force on the hull [N], + down (heavier)."""
        return 0.0
