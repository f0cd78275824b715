"""The controller's model of the vehicle: heave (eq. 13-18) and the ballast actuator limits as
the controller assumes them.

``VehicleModel.from_profile(profile)`` (the one place in vbs_control that reads profile keys)
composes vbs_sim's pieces: the heave coefficients (``vbs_sim.heave.HeaveParams`` at neutral
ballast; eq. 17 through ``vbs_sim.heave.eq17_acceleration_mps2``), the operating limits
(``vbs_sim.limits.VehicleLimits``: tank empty/full, rated depth, pump head), the pump curve
(``vbs_sim.pump.pump_model``, calibrated when a calibration record is given), the tank's air
cushion and the valve paths. Optional scale factors give a scenario a model that is wrong on
purpose (mass / drag errors of +-20 %). The estimator, the reference trajectory, the
controllers and the time-optimal bound all use this one object.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from vbs_sim.calibrated_pump import CalibratedPump
from vbs_sim.calibration import Calibration
from vbs_sim.heave import (
    HeaveParams,
    cap_fraction,
    eq17_acceleration_mps2,
    terminal_velocity_mps,
)
from vbs_sim.limits import VehicleLimits
from vbs_sim.profile import VehicleProfile
from vbs_sim.pump import Pump, pump_model
from vbs_sim.sensors import M3_PER_LITRE, PressureTransducer
from vbs_sim.tank import BallastTank
from vbs_sim.valves import HydraulicCircuit

RATE_MEMO_SIZE = 200_000       # entries before the memo of max_rate_kgps is cleared


@dataclass(frozen=True)
class VehicleModel:
    """Nominal heave and hydraulic parameters (SI)."""

    heave: HeaveParams              # eq. 15-17 at neutral ballast, rho_f the controller assumes
    dry_mass_kg: float              # m without ballast water
    atmospheric_pressure_pa: float  # P_a
    limits: VehicleLimits           # tank empty/full, rated depth, pump head (driver interlocks)
    pump: Pump | CalibratedPump
    tank: BallastTank
    circuit: HydraulicCircuit       # pump + valve paths (passive flow at depth)
    floor_depth_m: float | None = None
    inertia_scale: float = 1.0      # model error of m + m_a (1 = true) [-]
    flow_pulse_mass_kg: float = 0.0  # water mass of one flow-sensor pulse (0 = ideal) [kg]
    depth_count_m: float = 0.0      # depth of one pressure-ADC count (eq. 9-11; 0 = ideal) [m]

    def __post_init__(self):
        # max_rate_kgps memo on a 1 cm x 0.1 g grid (the reference asks ~40x a period)
        object.__setattr__(self, "_rate_memo", {})

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_profile(cls, profile: VehicleProfile, *, mass_scale: float = 1.0,
                     drag_scale: float = 1.0, density_kgpm3: float | None = None,
                     calibration: Calibration | None = None) -> VehicleModel:
        """Model of ``profile``; mass_scale multiplies the inertia m + m_a and drag_scale C_D
        (deliberate model errors; the mass error is of inertia: a weight error is a buoyancy
        bias, which the estimator learns). ``calibration``: the unit's calibration record,
        whose pump curve (if any) replaces the profile's (vbs_sim.pump.pump_model)."""
        for name, value in (("mass_scale", mass_scale), ("drag_scale", drag_scale)):
            if not 0.1 <= value <= 10.0:
                raise ValueError(f"VehicleModel: {name} = {value} outside [0.1, 10] (-)")
        rho = profile.surface_density_kgpm3 if density_kgpm3 is None else float(density_kgpm3)
        hull = profile.hull
        neutral_water_kg = rho * hull.displaced_volume_m3 - hull.dry_mass_kg   # eq. 14
        pump = pump_model(profile, calibration)
        return cls(
            heave=HeaveParams(mass_kg=hull.dry_mass_kg + neutral_water_kg,
                              added_mass_kg=profile.added_mass_kg,
                              drag_coefficient=hull.drag_coefficient * drag_scale,
                              projected_area_m2=hull.projected_area_m2,
                              density_kgpm3=rho,
                              gravity_mps2=profile.sea.gravity_mps2,
                              displaced_volume_m3=hull.displaced_volume_m3,
                              vertical_extent_m=profile.vertical_extent_m),
            dry_mass_kg=hull.dry_mass_kg,
            atmospheric_pressure_pa=profile.sea.atmospheric_pressure_pa,
            limits=VehicleLimits.from_profile(profile),
            inertia_scale=mass_scale,
            pump=pump,
            circuit=HydraulicCircuit(profile.valves, pump),
            tank=BallastTank.from_params(profile.tank),
            floor_depth_m=profile.sea.floor_depth_m,
            flow_pulse_mass_kg=M3_PER_LITRE / profile.sensor.flow.pulses_per_litre * rho,
            depth_count_m=PressureTransducer.from_profile(profile).depth_per_count_m(
                rho, profile.sea.gravity_mps2),
        )

    def scaled(self, *, mass_scale: float = 1.0, drag_scale: float = 1.0) -> VehicleModel:
        heave = replace(self.heave, drag_coefficient=self.heave.drag_coefficient * drag_scale)
        return replace(self, heave=heave, inertia_scale=self.inertia_scale * mass_scale)

    # -- heave (eq. 13-18) --------------------------------------------------------------
    @property
    def density_kgpm3(self) -> float:
        """rho_f the controller assumes [kg/m^3]."""
        return self.heave.density_kgpm3

    @property
    def gravity_mps2(self) -> float:
        return self.heave.gravity_mps2

    @property
    def neutral_water_mass_kg(self) -> float:
        """Water mass at dB = 0: rho V_di - m_dry (eq. 14)."""
        return self.density_kgpm3 * self.heave.displaced_volume_m3 - self.dry_mass_kg

    @property
    def inertia_kg(self) -> float:
        """m + m_a at neutral ballast (eq. 15 left side), times the model's inertia error."""
        return self.inertia_scale * self.heave.inertia_kg

    def inertia_at_kg(self, water_mass_kg: float) -> float:
        """m + m_a with ``water_mass_kg`` in the tank (eq. 15: the water is part of m; +-2 kg
        of ballast is +-5 % of the inertia), times the model's inertia error."""
        return self.inertia_scale * (self.heave.inertia_kg + water_mass_kg
                                     - self.neutral_water_mass_kg)

    @property
    def drag_k_kgpm(self) -> float:
        """k = 1/2 C_D rho A_p, so F_D = k |w| w (eq. 13)."""
        return self.heave.drag_factor_kgpm

    def acceleration_mps2(self, velocity_mps: float, net_buoyancy_kg: float) -> float:
        """Eq. 17 (vbs_sim.heave) with the model's inertia."""
        return eq17_acceleration_mps2(velocity_mps, net_buoyancy_kg, self.gravity_mps2,
                                      self.drag_k_kgpm, self.inertia_kg)

    def terminal_velocity_mps(self, net_buoyancy_kg: float) -> float:
        """Eq. 17 with dw/dt = 0: w = sign(dB) sqrt(g |dB| / k) (vbs_sim.heave)."""
        return terminal_velocity_mps(net_buoyancy_kg, self.heave)

    def emerged_depth_m(self, net_buoyancy_kg: float) -> float:
        """Depth of the hull top where a light body floats (<= 0) [m]: partial emergence
        (vbs_sim.heave.submerged_volume_m3) takes the cap volume |dB| / rho out of the
        water, cap_fraction(-z / H) = |dB| / (rho V_di); 0 when neutral or heavy, -H when
        lighter than the whole displacement (bisection on the monotone cap fraction)."""
        h, v = self.heave.vertical_extent_m, self.heave.displaced_volume_m3
        if net_buoyancy_kg >= 0.0 or h <= 0.0 or v <= 0.0:
            return 0.0
        frac = min(-net_buoyancy_kg / (self.density_kgpm3 * v), 1.0)
        lo, hi = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if cap_fraction(mid) < frac else (lo, mid)
        return -h * 0.5 * (lo + hi)

    def buoyancy_for_velocity_kg(self, velocity_mps: float) -> float:
        """Inverse of terminal_velocity_mps: dB = k |w| w / g."""
        return self.drag_k_kgpm * abs(velocity_mps) * velocity_mps / self.gravity_mps2

    # -- actuator limits (vbs_sim.limits) -------------------------------------------------
    @property
    def water_min_kg(self) -> float:
        """Tank empty limit [kg] (the driver's interlock)."""
        return self.limits.tank_empty_water_mass_kg

    @property
    def water_max_kg(self) -> float:
        """Tank full limit [kg] (the driver's interlock)."""
        return self.limits.tank_full_water_mass_kg

    @property
    def rated_depth_m(self) -> float:
        """No filling at/below this (the driver's interlock) [m]."""
        return self.limits.rated_depth_m

    @property
    def pump_max_pressure_pa(self) -> float:
        """Pump head limit [Pa]."""
        return self.limits.pump_max_pressure_pa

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
        """``max_rate_exact_kgps`` memoised on a 1 cm x 0.1 g grid (rates change by < 0.01 % over
        a cell; the reference trajectory asks about 40 times a period)."""
        zc, mc = int(float(depth_m) * 100.0 + 0.5), int(float(water_mass_kg) * 1.0e4 + 0.5)
        key = (direction, zc, mc)
        memo = self._rate_memo
        rate = memo.get(key)
        if rate is None:
            if len(memo) > RATE_MEMO_SIZE:
                memo.clear()
            rate = memo[key] = self.max_rate_exact_kgps(direction, zc * 0.01, mc * 1.0e-4)
        return rate

    def max_rate_exact_kgps(self, direction: int, depth_m: float, water_mass_kg: float) -> float:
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

    def applied_rate_kgps(self, voltage_v: float, direction: int, fill_open: bool,
                          drain_open: bool, depth_m: float, water_mass_kg: float) -> float:
        """Flow into the tank [kg/s] (+ fills) that an applied pump/valve state gives here:
        the pump curve and the passive valve flow (vbs_sim.valves), what the driver's
        ActuatorState reports it is doing."""
        q_in, _, _ = self.circuit.flows(voltage_v, direction, fill_open, drain_open,
                                        self.sea_pressure_pa(depth_m),
                                        self.tank_pressure_pa(water_mass_kg),
                                        self.density_kgpm3)
        return q_in * self.density_kgpm3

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

