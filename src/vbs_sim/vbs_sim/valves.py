"""Solenoid valves and the hydraulic circuit between sea and tank (paper Fig. 7).

Circuit (assumed from Fig. 7, "diaphragm pumps" in the plural): two paths, each a diaphragm
pump in series with a normally-closed solenoid valve:
  fill path   sea -> fill pump  -> fill valve  -> tank
  drain path tank -> drain pump -> drain valve -> sea
The command's ``pump_direction`` (+1 fill, -1 drain) selects which pump runs at
``pump_voltage_v``. A diaphragm pump's inlet/outlet check valves pass forward flow, so an
OPEN valve also lets water flow passively in its path's forward direction when the pressures
push that way: into the tank through the fill path when p_sea > p_tank, out of the tank
through the drain path when p_tank > p_sea (e.g. near the surface after a fill). Reverse
flow through a path is blocked by the check valves. A closed valve blocks its path.

Passive flow is orifice flow Q = C_d A sqrt(2 |dp| / rho), made linear below a small
``laminar_transition_pa`` (Q = C_d A sqrt(2/rho) dp / sqrt(|dp| + dp_lam)) so that the
flow is smooth at dp = 0 for the fixed-step integrator. A running pump's path carries
max(pump curve flow, passive flow).
"""
from __future__ import annotations

import math

from vbs_sim.calibrated_pump import CalibratedPump
from vbs_sim.profile import VehicleProfile
from vbs_sim.profile_schema import ValveParams
from vbs_sim.pump import Pump, pump_model

FILL = 1
DRAIN = -1


def orifice_flow_m3ps(dp_pa: float, area_m2: float, discharge_coefficient: float,
                      density_kgpm3: float, laminar_transition_pa: float) -> float:
    """Signed orifice flow in the direction of dp [m^3/s] (smoothed sqrt law)."""
    k = discharge_coefficient * area_m2 * math.sqrt(2.0 / density_kgpm3)
    return k * dp_pa / math.sqrt(abs(dp_pa) + laminar_transition_pa)


class HydraulicCircuit:
    """Flows between sea and tank for given actuator states and pressures."""

    __slots__ = ("pump", "area_m2", "discharge_coefficient", "laminar_transition_pa",
                 "coil_power_w", "_k_sqrt2")

    def __init__(self, valves: ValveParams, pump: Pump | CalibratedPump):
        self.pump = pump
        self.area_m2 = math.pi * valves.orifice_diameter_m ** 2 / 4.0
        self.discharge_coefficient = valves.discharge_coefficient
        self.laminar_transition_pa = valves.laminar_transition_pa
        self.coil_power_w = valves.coil_power_w
        self._k_sqrt2 = self.discharge_coefficient * self.area_m2 * math.sqrt(2.0)

    @classmethod
    def from_profile(cls, profile: VehicleProfile) -> HydraulicCircuit:
        return cls(profile.valves, pump_model(profile))

    def passive_flow_m3ps(self, dp_forward_pa: float, density_kgpm3: float) -> float:
        """Forward flow through an open path driven by dp_forward > 0 (0 otherwise)."""
        if dp_forward_pa <= 0.0:
            return 0.0
        return (self._k_sqrt2 / math.sqrt(density_kgpm3) * dp_forward_pa
                / math.sqrt(dp_forward_pa + self.laminar_transition_pa))

    def flows(self, voltage_v: float, direction: int, fill_open: bool, drain_open: bool,
              sea_pressure_pa: float, tank_pressure_pa: float,
              density_kgpm3: float) -> tuple[float, float, float]:
        """Returns (net flow into the tank [m^3/s], flow the running pump delivers [m^3/s],
        pressure difference it works against [Pa])."""
        q_in = 0.0
        pump_q = 0.0
        pump_dp = 0.0
        dp_sea_tank = sea_pressure_pa - tank_pressure_pa
        if fill_open:
            passive = self.passive_flow_m3ps(dp_sea_tank, density_kgpm3)
            q = passive
            if direction == FILL:
                pump_dp = -dp_sea_tank                      # tank air - sea
                pump_q = self.pump.flow_m3ps(voltage_v, pump_dp)
                if pump_q > q:
                    q = pump_q
                else:
                    pump_q = 0.0                            # overrun by the sea: no pump work
            q_in += q
        elif direction == FILL:
            pump_dp = self.pump.shutoff_pressure_pa         # dead-headed against the valve
        if drain_open:
            passive = self.passive_flow_m3ps(-dp_sea_tank, density_kgpm3)
            q = passive
            if direction == DRAIN:
                pump_dp = dp_sea_tank                       # sea - tank air
                pump_q = self.pump.flow_m3ps(voltage_v, pump_dp)
                if pump_q > q:
                    q = pump_q
                else:
                    pump_q = 0.0
            q_in -= q
        elif direction == DRAIN:
            pump_dp = self.pump.shutoff_pressure_pa
        return q_in, pump_q, pump_dp

    def valve_power_w(self, fill_open: bool, drain_open: bool) -> float:
        return self.coil_power_w * (int(fill_open) + int(drain_open))
