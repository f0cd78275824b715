"""Energy references of one leg (a GoToDepth goal): eq. 19 with the real pump curve, and
eq. 20, against which the pump energy the driver measures is reported.

A leg from rest at z_0 to rest at z_1 needs a net buoyancy change and its undoing: for a
descent the tank takes in |dB| (to go heavy) near z_0 and gives it back near z_1 (to stop
neutral); for an ascent it gives |dB| out near z_0 and takes it back near z_1. The leg's dB
is its PEAK |net buoyancy| (what it actually rode on; the controller's estimate in the node,
the plant's truth in the bench): a slower leg uses a smaller dB, which is how the economy
mode saves energy.

- ``eq19_ideal_j`` = |dB| g H_op (the paper's eq. 19, H_op the deeper end of the leg): the
  ideal work of expelling |dB| against the sea at H_op.
- ``eq19_pump_j``: the same two water movements done by the REAL pump at its best operating
  point: each costs |dB| x e(head), e = min over the pump's voltage range of P_el / mdot
  (vbs_sim.pump: no-load current + hydraulic power over the hydraulic efficiency) against
  the head there (drain: sea - tank air; fill: tank air - sea), and nothing where the head
  pushes the water the wanted way (an open valve does it: filling at depth). This is the
  GoToDepth result's ``energy_eq19_j``: the least the pump could have spent on the leg's dB.
- ``eq20_j`` = 0.5 rho w^2 C_D A_p H / eta_prop + E_0 (eq. 20) with w the leg's mean speed
  (distance / arrival time) and H its distance: a propeller moving the body the same way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from vbs_sim.energy import propeller_energy_j, vbs_energy_j
from vbs_sim.profile import VehicleProfile

from .model import VehicleModel

_VOLTAGE_STEPS = 11


@dataclass(frozen=True)
class LegEnergy:
    model: VehicleModel
    propeller_efficiency: float
    propeller_no_load_energy_j: float
    projected_area_m2: float
    drag_coefficient: float

    @classmethod
    def from_profile(cls, profile: VehicleProfile, model: VehicleModel | None = None
                     ) -> LegEnergy:
        return cls(model or VehicleModel.from_profile(profile),
                   profile.design.propeller_efficiency,
                   profile.design.propeller_no_load_energy_j,
                   profile.hull.projected_area_m2, profile.hull.drag_coefficient)

    def energy_per_kg_j(self, direction: int, depth_m: float, water_mass_kg: float) -> float:
        """Least pump energy per kg moved in ``direction`` (+1 fill, -1 drain) here [J/kg];
        0 when the head pushes the water that way by itself, inf past the pump's head."""
        m = self.model
        p_sea, p_tank = m.sea_pressure_pa(depth_m), m.tank_pressure_pa(water_mass_kg)
        head = (p_tank - p_sea) if direction > 0 else (p_sea - p_tank)
        if head <= 0.0:
            return 0.0
        pump = m.pump
        best = math.inf
        for v in np.linspace(pump.min_voltage_v, pump.max_voltage_v, _VOLTAGE_STEPS):
            q = pump.flow_m3ps(float(v), head)
            if q > 0.0:
                best = min(best, pump.electrical_power_w(float(v), q, head)
                           / (q * m.density_kgpm3))
        return best

    def eq19_pump_j(self, start_depth_m: float, target_depth_m: float,
                    peak_buoyancy_kg: float) -> float:
        """The leg's two water movements of |dB| by the real pump at its best point [J]."""
        b = abs(peak_buoyancy_kg)
        if b <= 0.0:
            return 0.0
        n = self.model.neutral_water_mass_kg
        s = 1 if target_depth_m >= start_depth_m else -1
        # descent: fill b at the start (tank n -> n + b), drain it at the target;
        # ascent: drain b at the start (n -> n - b), fill it back at the target
        first = self.energy_per_kg_j(s, start_depth_m, n + 0.5 * s * b)
        second = self.energy_per_kg_j(-s, target_depth_m, n + 0.5 * s * b)
        return b * (first + second)

    def eq19_ideal_j(self, start_depth_m: float, target_depth_m: float,
                     peak_buoyancy_kg: float) -> float:
        """Eq. 19: |dB| g H_op with H_op the deeper end of the leg [J]."""
        return float(vbs_energy_j(abs(peak_buoyancy_kg), max(start_depth_m, target_depth_m),
                                  self.model.gravity_mps2))

    def eq20_j(self, distance_m: float, mean_speed_mps: float) -> float:
        """Eq. 20 over the leg's distance at its mean speed [J]."""
        if not math.isfinite(mean_speed_mps):
            return math.nan
        return float(propeller_energy_j(mean_speed_mps, abs(distance_m),
                                        self.model.density_kgpm3, self.drag_coefficient,
                                        self.projected_area_m2, self.propeller_efficiency,
                                        self.propeller_no_load_energy_j))
