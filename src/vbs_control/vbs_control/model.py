"""The controller's model of the vehicle: heave (eq. 13-18) and the ballast actuator limits.

Built from a vbs_sim profile (the one place in vbs_control that reads profile keys), with
optional scale factors so a scenario can give the controller a model that is wrong on
purpose (mass / drag errors of +-20 %). The estimator, the reference trajectory, the
controllers and the time-optimal bound all use this one object.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from vbs_sim.pump import Pump
from vbs_sim.sensors import PressureTransducer
from vbs_sim.tank import BallastTank
from vbs_sim.valves import HydraulicCircuit

LITRE_M3 = 1.0e-3   # [m^3/L]


@dataclass(frozen=True)
class HeaveModel:
    """Nominal heave and hydraulic parameters (SI)."""

    dry_mass_kg: float              # m without ballast water
    added_mass_kg: float            # m_a
    drag_coefficient: float         # C_D
    projected_area_m2: float        # A_p
    density_kgpm3: float            # rho_f the controller assumes
    displaced_volume_m3: float      # V_di
    gravity_mps2: float             # g
    atmospheric_pressure_pa: float  # P_a
    water_min_kg: float             # tank empty limit (driver) [kg]
    water_max_kg: float             # tank full limit (driver) [kg]
    rated_depth_m: float            # no filling at/below this (driver interlock) [m]
    pump_max_pressure_pa: float     # pump head limit [Pa]
    pump: Pump
    tank: BallastTank
    circuit: HydraulicCircuit       # pump + valve paths (passive flow at depth)
    floor_depth_m: float | None = None
    inertia_scale: float = 1.0      # model error of m + m_a (1 = true) [-]
    flow_pulse_mass_kg: float = 0.0  # water mass of one flow-sensor pulse (0 = ideal) [kg]
    depth_count_m: float = 0.0      # depth of one pressure-ADC count (eq. 9-11; 0 = ideal) [m]

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_profile(cls, profile: Any, *, mass_scale: float = 1.0, drag_scale: float = 1.0,
                     density_kgpm3: float | None = None) -> HeaveModel:
        """Model of ``profile``; mass_scale multiplies the inertia m + m_a and drag_scale C_D
        (deliberate model errors; the mass error is of inertia: a weight error is a buoyancy
        bias, which the estimator learns)."""
        for name, value in (("mass_scale", mass_scale), ("drag_scale", drag_scale)):
            if not 0.1 <= value <= 10.0:
                raise ValueError(f"HeaveModel: {name} = {value} outside [0.1, 10] (-)")
        from vbs_drivers.limits import DriverLimits

        limits = DriverLimits.from_profile(profile)
        rho = profile.surface_density_kgpm3 if density_kgpm3 is None else float(density_kgpm3)
        return cls(
            dry_mass_kg=profile.hull.dry_mass_kg,
            added_mass_kg=profile.added_mass_kg,
            inertia_scale=mass_scale,
            drag_coefficient=profile.hull.drag_coefficient * drag_scale,
            projected_area_m2=profile.hull.projected_area_m2,
            density_kgpm3=rho,
            displaced_volume_m3=profile.hull.displaced_volume_m3,
            gravity_mps2=profile.sea.gravity_mps2,
            atmospheric_pressure_pa=profile.sea.atmospheric_pressure_pa,
            water_min_kg=limits.tank_empty_water_mass_kg,
            water_max_kg=limits.tank_full_water_mass_kg,
            rated_depth_m=limits.rated_depth_m,
            pump_max_pressure_pa=limits.pump_max_pressure_pa,
            pump=Pump.from_profile(profile),
            circuit=HydraulicCircuit(profile.valves, Pump.from_profile(profile)),
            tank=BallastTank.from_params(profile.tank),
            floor_depth_m=profile.sea.floor_depth_m,
            flow_pulse_mass_kg=LITRE_M3 / profile.sensor.flow.pulses_per_litre * rho,
            depth_count_m=PressureTransducer.from_profile(profile).depth_per_count_m(
                rho, profile.sea.gravity_mps2),
        )

    def scaled(self, *, mass_scale: float = 1.0, drag_scale: float = 1.0) -> HeaveModel:
        return replace(self, inertia_scale=self.inertia_scale * mass_scale,
                       drag_coefficient=self.drag_coefficient * drag_scale)

    # -- heave (eq. 13-18) --------------------------------------------------------------
    @property
    def neutral_water_mass_kg(self) -> float:
        """Water mass at dB = 0: rho V_di - m_dry (eq. 14)."""
        return self.density_kgpm3 * self.displaced_volume_m3 - self.dry_mass_kg

    @property
    def inertia_kg(self) -> float:
        """m + m_a at neutral ballast (eq. 15 left side)."""
        return self.inertia_scale * (self.dry_mass_kg + self.neutral_water_mass_kg
                                     + self.added_mass_kg)

    @property
    def drag_k_kgpm(self) -> float:
        """k = 1/2 C_D rho A_p, so F_D = k |w| w (eq. 13)."""
        return 0.5 * self.drag_coefficient * self.density_kgpm3 * self.projected_area_m2

    def acceleration_mps2(self, velocity_mps: float, net_buoyancy_kg: float) -> float:
        """Eq. 17."""
        k = self.drag_k_kgpm
        return (self.gravity_mps2 * net_buoyancy_kg
                - k * abs(velocity_mps) * velocity_mps) / self.inertia_kg

    def terminal_velocity_mps(self, net_buoyancy_kg: float) -> float:
        """Eq. 17 with dw/dt = 0: w = sign(dB) sqrt(g |dB| / k)."""
        return math.copysign(math.sqrt(self.gravity_mps2 * abs(net_buoyancy_kg)
                                       / self.drag_k_kgpm), net_buoyancy_kg)

    def buoyancy_for_velocity_kg(self, velocity_mps: float) -> float:
        """Inverse of terminal_velocity_mps: dB = k |w| w / g."""
        return self.drag_k_kgpm * abs(velocity_mps) * velocity_mps / self.gravity_mps2

    @property
    def buoyancy_limits_kg(self) -> tuple[float, float]:
        """dB at the empty and full tank limits, with the nominal neutral water mass."""
        n = self.neutral_water_mass_kg
        return self.water_min_kg - n, self.water_max_kg - n

    def fill_limit_depth_m(self, margin_counts: float) -> float:
        """Deepest depth at which the controller asks for a fill [m]: the driver forbids
        filling at/below the rated depth as MEASURED (quantised: one ADC count is
        depth_count_m), so ``margin_counts`` counts shallower a fill is sure to pass."""
        return self.rated_depth_m - margin_counts * self.depth_count_m

    # -- hydraulics ---------------------------------------------------------------------
    def sea_pressure_pa(self, depth_m: float) -> float:
        """Absolute sea pressure, hydrostatic with the model density (inverse of eq. 11)."""
        return self.atmospheric_pressure_pa + self.density_kgpm3 * self.gravity_mps2 * max(
            depth_m, 0.0)

    def tank_pressure_pa(self, water_mass_kg: float) -> float:
        """Air cushion pressure of the sealed tank (eq. 4)."""
        v = min(max(water_mass_kg, 0.0) / self.density_kgpm3, self.tank.max_water_volume_m3)
        return self.tank.air_pressure_pa(v, self.tank.sealed_air_content)

    def max_rate_kgps(self, direction: int, depth_m: float, water_mass_kg: float) -> float:
        """Largest |flow| in ``direction`` (+1 fill, -1 drain) at this depth and tank content
        [kg/s] (>= 0): the path with its valve open and the pump at full voltage, i.e. the
        larger of the pump-curve flow and the passive flow (vbs_sim.valves), with the pump
        head limit of the driver's interlock."""
        p_sea = self.sea_pressure_pa(depth_m)
        p_tank = self.tank_pressure_pa(water_mass_kg)
        head = (p_tank - p_sea) if direction > 0 else (p_sea - p_tank)
        if head > self.pump_max_pressure_pa:
            return 0.0
        q_in, _, _ = self.circuit.flows(self.pump.max_voltage_v, direction, direction > 0,
                                        direction < 0, p_sea, p_tank, self.density_kgpm3)
        return max(direction * q_in, 0.0) * self.density_kgpm3

    def min_rate_kgps(self, direction: int, depth_m: float, water_mass_kg: float) -> float:
        """Smallest non-zero |flow| (pump at its minimum voltage) [kg/s]."""
        p_sea = self.sea_pressure_pa(depth_m)
        p_tank = self.tank_pressure_pa(water_mass_kg)
        head = (p_tank - p_sea) if direction > 0 else (p_sea - p_tank)
        return self.pump.min_flow_m3ps(head) * self.density_kgpm3

    def passive_rate_kgps(self, direction: int, depth_m: float, water_mass_kg: float) -> float:
        """|flow| through the path of ``direction`` with its valve open and the pump off
        [kg/s] (>= 0): orifice flow when the pressures push that way (vbs_sim.valves), e.g.
        ~0.1 kg/s into the tank at 60 m. It flows while the valve opens and closes."""
        p_sea = self.sea_pressure_pa(depth_m)
        p_tank = self.tank_pressure_pa(water_mass_kg)
        q_in, _, _ = self.circuit.flows(0.0, 0, direction > 0, direction < 0, p_sea, p_tank,
                                        self.density_kgpm3)
        return max(direction * q_in, 0.0) * self.density_kgpm3

    def pulse_quantum_kg(self, direction: int, depth_m: float, water_mass_kg: float,
                         period_s: float) -> float:
        """Smallest water mass a ballast pulse moves in ``direction`` [kg]: with passive
        flow, the valve is open for two control periods (it opens, then closes one period
        later after the pump stop: vbs_drivers.sequencer) even for a one-period request;
        without it, one period of the pump at its minimum (9 V) flow."""
        passive = self.passive_rate_kgps(direction, depth_m, water_mass_kg)
        if passive > 0.0:
            return 2.0 * passive * period_s
        return self.min_rate_kgps(direction, depth_m, water_mass_kg) * period_s

