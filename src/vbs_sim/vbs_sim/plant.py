"""The VBS plant: heave (eq. 13-18) + ballast tank (eq. 3-4) + pumps/valves, one RK4 step.

State integrated together by classical RK4 with the actuator command held over the step:
depth of the hull top z, heave velocity w, water volume V_w and water mass m_w in the tank.
Between steps (events, not integrated): the relief valve vents air (tank.py), the tank
bounds clip the water volume, the surface/floor bounds clip the hull.

Per-step cost is a few dozen float operations per RK4 stage (no arrays, no allocation but
the returned PlantState), so it runs at 100 Hz in a node and ~10^4-10^5 steps/s in benches.

Eq. 17 is written out inline in ``_derivs`` (with emergence, surface damping and the water
mass in the inertia) rather than calling ``vbs_sim.heave.heave_acceleration_mps2``: the plant
steps at 100 Hz in a node and 10^4-10^5 times a second in benches, and a call per RK4 stage
costs. Keep the two in step.

Disturbances (vbs_sim.disturbance): ``Plant(..., disturbance=d)`` takes the sea density and an
external vertical force from ``d`` in every evaluation of the derivatives.
Hardware faults (vbs_sim.faults): ``Plant(..., faults=PlantFaults(schedule))`` is the one hook
for what breaks in the vehicle (pump, valves, transducer, a leak into the tank); the plant asks
it at the start of every step and applies it where the hardware fails.

Drop weight (vbs_sim.drop_weight): a command with ``release_drop_weight`` (the Uno's
release output) or ``release_drop_weight()`` takes its mass and volume out of the dry mass
and V_di of eq. 14-16 for good; ``PlantState.drop_weight_released`` says so.

Sign conventions (docs/contracts.md): z, w positive down; dB = m_total - rho V_sub > 0 sinks;
water flow positive INTO the tank; pressures absolute [Pa].
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, replace

from vbs_sim.disturbance import Disturbance
from vbs_sim.faults import PlantFaults
from vbs_sim.heave import cap_fraction, waterplane_fraction
from vbs_sim.profile import VehicleProfile, load_profile
from vbs_sim.profile_schema import ProfileError
from vbs_sim.pump import pump_model
from vbs_sim.seawater import SeaWater
from vbs_sim.sensors import FlowSensor, PressureTransducer, voltage_to_adc_counts
from vbs_sim.tank import BallastTank
from vbs_sim.valves import HydraulicCircuit


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """What the driver asks of the hardware. pump_direction: +1 fill, -1 drain, 0 off.
    release_drop_weight: the drop-weight release output (latched by the hardware)."""
    pump_voltage_v: float = 0.0
    pump_direction: int = 0
    fill_valve_open: bool = False
    drain_valve_open: bool = False
    release_drop_weight: bool = False

    def __post_init__(self) -> None:
        if self.pump_direction not in (-1, 0, 1):
            raise ValueError(f"pump_direction = {self.pump_direction!r}: allowed -1, 0, +1")
        if not self.pump_voltage_v >= 0.0:
            raise ValueError(f"pump_voltage_v = {self.pump_voltage_v!r} [V]: must be >= 0")


IDLE = ActuatorCommand()


@dataclass(frozen=True, slots=True)
class PlantState:
    """Ground truth after a step (SI units; see docs/contracts.md)."""
    t_s: float
    depth_m: float                 # depth of the hull top, < 0 when it pierces the surface
    heave_velocity_mps: float
    heave_acceleration_mps2: float
    water_mass_kg: float
    water_volume_m3: float
    fill_fraction: float           # water volume / inner volume
    tank_air_pressure_pa: float
    sea_pressure_pa: float         # at depth_m (atmospheric when above the surface)
    net_buoyancy_kg: float         # m_total - rho V_sub (eq. 14 with emergence)
    total_mass_kg: float
    water_density_kgpm3: float
    water_flow_kgps: float         # mean over the last step, + into the tank
    pump_power_w: float            # mean over the last step
    pump_energy_j: float           # cumulative
    valve_energy_j: float          # cumulative
    relief_valve_open: bool        # vented during the last step
    on_surface: bool
    on_floor: bool
    flow_pulses: int               # cumulative hall sensor pulses (both directions)
    drop_weight_released: bool = False   # the drop weight is gone (vbs_sim.drop_weight)
    drop_weight_release_t_s: float = float("nan")   # [s] when (nan: attached)


class Plant:
    """``Plant(profile, initial_depth_m=0.0, initial_water_mass_kg=None, seed=None,
    disturbance=None, initial_heave_velocity_mps=0.0, faults=None)``.

    ``initial_water_mass_kg`` None takes the profile's ``tank.initial_water_mass_kg``, or
    the neutral water mass when that is null too. ``seed`` seeds the sensor noise.
    ``disturbance`` (a vbs_sim.disturbance.Disturbance) changes the sea density and adds an
    external vertical force; None: the calm sea of the profile.
    ``faults`` (a vbs_sim.faults.PlantFaults): hardware faults, scheduled or injected at run
    time; None: the hardware works.
    ``step(dt)`` integrates in equal RK4 substeps no longer than ``max_substep_s`` (numerical:
    the floating hull's heave period is ~1.2 s, so coarse steps would be unstable there).
    """

    def __init__(self, profile: VehicleProfile | str | None = None, initial_depth_m: float = 0.0,
                 initial_water_mass_kg: float | None = None, seed: int | None = None,
                 max_substep_s: float = 0.05, disturbance: Disturbance | None = None,
                 initial_heave_velocity_mps: float = 0.0, faults: PlantFaults | None = None):
        if profile is None or isinstance(profile, str):
            profile = load_profile(profile or "standalone_vbs")
        self.profile = profile
        self.sea = SeaWater(profile.sea)
        self.tank = BallastTank.from_params(profile.tank)
        self.pump = pump_model(profile)
        self.disturbance = disturbance
        self.faults = faults
        self._pump_failed = False        # the faults' state over the present step
        self._leak_kgps = 0.0
        self.circuit = HydraulicCircuit(profile.valves, self.pump)
        self.transducer = PressureTransducer.from_profile(profile)
        self.flow_sensor = FlowSensor.from_profile(profile)
        if not max_substep_s > 0.0:
            raise ValueError(f"max_substep_s = {max_substep_s!r} [s]: must be > 0")
        self.max_substep_s = max_substep_s
        self.rng = random.Random(seed)

        hull = profile.hull
        self._m_dry = hull.dry_mass_kg
        self._m_a = profile.added_mass_kg
        self._v_di = hull.displaced_volume_m3
        self._height = profile.vertical_extent_m
        self._drag = 0.5 * hull.drag_coefficient * hull.projected_area_m2   # x rho: eq. 13
        self._g = profile.sea.gravity_mps2
        self._floor = profile.sea.floor_depth_m
        self._awash = hull.awash_tolerance_m
        self._zeta = hull.surface_damping_ratio
        self._a_max = 1.5 * self._v_di / self._height       # largest horizontal section
        self._v_inner = self.tank.inner_volume_m3
        self._v_w_max = self.tank.max_water_volume_m3
        self._const_rho = self.sea.model == "constant"
        self._rho0 = self.sea.rho0_kgpm3
        self._p_atm = self.sea.p_atm_pa
        if self._floor is not None and self._floor <= self._height:
            raise ProfileError(f"sea.floor_depth_m = {self._floor} m must exceed the hull "
                               f"height {self._height:.3f} m")

        if initial_water_mass_kg is None:
            initial_water_mass_kg = profile.initial_water_mass_kg
        rho_w = self.sea.density_kgpm3(max(initial_depth_m, 0.0))
        v_w = initial_water_mass_kg / rho_w
        if not 0.0 <= v_w <= self._v_w_max:
            raise ValueError(f"initial_water_mass_kg = {initial_water_mass_kg} kg: allowed "
                             f"[0, {self._v_w_max * rho_w:.3f}] kg (tank capacity)")
        z = float(initial_depth_m)
        if z < -self._height:
            raise ValueError(f"initial_depth_m = {z} m: the hull (height {self._height:.3f} m) "
                             f"would be out of the water; allowed >= {-self._height:.3f}")
        if self._floor is not None and z + self._height > self._floor:
            raise ValueError(f"initial_depth_m = {z} m puts the hull below the sea floor "
                             f"(sea.floor_depth_m = {self._floor} m)")
        self._t = 0.0
        self._z = z
        self._w = float(initial_heave_velocity_mps)
        self._v_w = v_w
        self._m_w = initial_water_mass_kg
        self._air = self.tank.sealed_air_content
        self._air, _ = self.tank.vent(v_w, self._air, self.sea.pressure_pa(z))
        self._pump_energy = 0.0
        self._valve_energy = 0.0
        self._release_t = math.nan                       # drop weight attached
        self.state = self._make_state(0.0, 0.0, False)

    # ------------------------------------------------------------------ drop weight
    @property
    def drop_weight_released(self) -> bool:
        return not math.isnan(self._release_t)

    def release_drop_weight(self) -> bool:
        """Let the drop weight go now (irreversible; True if it was attached): eq. 14-16
        without its mass m_dw and volume V_dw (vbs_sim.drop_weight)."""
        if self.drop_weight_released or self.profile.drop_weight.mass_kg <= 0.0:
            return False
        dw = self.profile.drop_weight
        self._m_dry -= dw.mass_kg
        self._v_di -= dw.volume_m3
        self._release_t = self._t
        self.state = replace(self.state, drop_weight_released=True,
                             drop_weight_release_t_s=self._t,
                             net_buoyancy_kg=self._net_buoyancy(self._z, self._m_w,
                                                                self._density(self._z)),
                             total_mass_kg=self._m_dry + self._m_w)
        return True

    # ------------------------------------------------------------------ physics
    def _density(self, z: float) -> float:
        rho = self._rho0 if self._const_rho else self.sea.density_kgpm3(z)
        if self.disturbance is not None:
            rho = self.disturbance.density_kgpm3(self._t, z, rho)
        return rho

    def _sea_pressure(self, z: float) -> float:
        if z <= 0.0:
            return self._p_atm
        if self._const_rho:
            return self._p_atm + self._rho0 * self._g * z
        return self.sea.pressure_pa(z)

    def _net_buoyancy(self, z: float, m_w: float, rho: float) -> float:
        v_sub = self._v_di
        if z < 0.0:
            v_sub *= 1.0 - cap_fraction(-z / self._height)
        return self._m_dry + m_w - rho * v_sub             # eq. 14

    def _derivs(self, z: float, w: float, v_w: float, m_w: float, cmd: ActuatorCommand):
        rho = self._density(z)
        p_sea = self._sea_pressure(z)
        p_tank = self.tank.air_pressure_pa(v_w, self._air)
        direction = 0 if self._pump_failed else cmd.pump_direction   # fault: no water moved
        q, pump_q, pump_dp = self.circuit.flows(cmd.pump_voltage_v, direction,
                                                cmd.fill_valve_open, cmd.drain_valve_open,
                                                p_sea, p_tank, rho)
        if (q < 0.0 and v_w <= 0.0) or (q > 0.0 and v_w >= self._v_w_max):
            q = 0.0                                        # empty / full: no further flow
            pump_q = 0.0
        if q >= 0.0:
            dm = rho * q                                   # sea water enters at rho(z)
        else:
            dm = (m_w / v_w if v_w > 0.0 else rho) * q     # tank water leaves
        if self._leak_kgps and v_w < self._v_w_max:        # fault: a leak into the tank
            q += self._leak_kgps / rho
            dm += self._leak_kgps
        d_b = self._net_buoyancy(z, m_w, rho)
        inertia = self._m_dry + m_w + self._m_a
        force = d_b * self._g - self._drag * rho * abs(w) * w   # eq. 15
        if z < 0.0 and self._zeta > 0.0:                   # wave-radiation stand-in
            k = rho * self._g * self._a_max * waterplane_fraction(-z / self._height)
            force -= 2.0 * self._zeta * math.sqrt(k * inertia) * w
        a = force / inertia                  # eq. 16-17 (heave.heave_acceleration_mps2 inline)
        if self.disturbance is not None:                   # external force, + down
            a += self.disturbance.force_n(self._t, z, w) / inertia
        if cmd.pump_direction != 0 and self._pump_failed:
            power = self.pump.electrical_power_w(cmd.pump_voltage_v, 0.0, 0.0)   # no-load
        elif cmd.pump_direction != 0:
            power = self.pump.electrical_power_w(cmd.pump_voltage_v, pump_q, pump_dp)
        else:
            power = 0.0
        return w, a, q, dm, power                          # eq. 18: dz/dt = w

    def step(self, dt_s: float, cmd: ActuatorCommand = IDLE) -> PlantState:
        """Advance by dt_s [s] with ``cmd`` held; returns (and stores) the new PlantState."""
        if not dt_s > 0.0:
            raise ValueError(f"dt_s = {dt_s!r} [s]: must be > 0")
        if self.faults is not None:
            f = self.faults
            f.observe(self._t, self._z)
            cmd = f.command(cmd)
            self._pump_failed, self._leak_kgps = f.pump_failed, f.leak_kgps
        if cmd.release_drop_weight and not self.drop_weight_released:
            self.release_drop_weight()
        n = 1 if dt_s <= self.max_substep_s else math.ceil(dt_s / self.max_substep_s)
        if n == 1:
            self.state = self._substep(dt_s, cmd)
            return self.state
        m0, e0, vented = self._m_w, self._pump_energy, False
        h = dt_s / n
        for _ in range(n):
            s = self._substep(h, cmd)
            vented |= s.relief_valve_open
        self.state = self._make_state((self._m_w - m0) / dt_s, (self._pump_energy - e0) / dt_s,
                                      vented, s.on_floor)
        return self.state

    def _substep(self, dt_s: float, cmd: ActuatorCommand) -> PlantState:
        z, w, v, m = self._z, self._w, self._v_w, self._m_w
        h = dt_s
        k1z, k1w, k1v, k1m, p1 = self._derivs(z, w, v, m, cmd)
        k2z, k2w, k2v, k2m, p2 = self._derivs(z + 0.5 * h * k1z, w + 0.5 * h * k1w,
                                              v + 0.5 * h * k1v, m + 0.5 * h * k1m, cmd)
        k3z, k3w, k3v, k3m, p3 = self._derivs(z + 0.5 * h * k2z, w + 0.5 * h * k2w,
                                              v + 0.5 * h * k2v, m + 0.5 * h * k2m, cmd)
        k4z, k4w, k4v, k4m, p4 = self._derivs(z + h * k3z, w + h * k3w,
                                              v + h * k3v, m + h * k3m, cmd)
        s = h / 6.0
        z_new = z + s * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
        w_new = w + s * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        v_new = v + s * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        m_new = m + s * (k1m + 2.0 * k2m + 2.0 * k3m + k4m)
        pump_power = (p1 + 2.0 * p2 + 2.0 * p3 + p4) / 6.0

        # tank bounds (water cannot go below empty nor above full)
        if v_new <= 0.0:
            v_new, m_new = 0.0, 0.0
        elif v_new > self._v_w_max:
            m_new *= self._v_w_max / v_new
            v_new = self._v_w_max
        if m_new < 0.0:
            m_new = 0.0
        # hull bounds: never fully out of the water; never through the floor
        on_floor = False
        if z_new < -self._height:
            z_new = -self._height
            w_new = max(w_new, 0.0)
        if self._floor is not None and z_new + self._height >= self._floor:
            z_new = self._floor - self._height
            if w_new > 0.0:
                w_new = 0.0
            on_floor = True

        # flow sensor (sees the volume that passed the common line, not a leak) and energies
        if self._leak_kgps and v < self._v_w_max:
            self.flow_sensor.update(v_new - v - self._leak_kgps / self._density(z) * h, h)
        else:
            self.flow_sensor.update(v_new - v, h)
        self._pump_energy += pump_power * h
        self._valve_energy += self.circuit.valve_power_w(cmd.fill_valve_open,
                                                         cmd.drain_valve_open) * h
        water_flow_kgps = (m_new - m) / h
        self._t += h
        self._z, self._w, self._v_w, self._m_w = z_new, w_new, v_new, m_new
        # relief valve: vent air when p_tank - p_sea exceeds the cracking pressure
        self._air, vented = self.tank.vent(v_new, self._air, self._sea_pressure(z_new))
        return self._make_state(water_flow_kgps, pump_power, vented, on_floor)

    def _make_state(self, water_flow_kgps: float, pump_power_w: float, vented: bool,
                    on_floor: bool = False) -> PlantState:
        z, w, m_w = self._z, self._w, self._m_w
        rho = self._density(z)
        d_b = self._net_buoyancy(z, m_w, rho)
        if on_floor and d_b > 0.0:
            a = 0.0                                        # the floor carries the excess weight
        else:
            a = self._derivs(z, w, self._v_w, m_w, IDLE)[1]
        if self._floor is not None and z + self._height >= self._floor - 1e-12:
            on_floor = True
        return PlantState(
            t_s=self._t, depth_m=z, heave_velocity_mps=w, heave_acceleration_mps2=a,
            water_mass_kg=m_w, water_volume_m3=self._v_w,
            fill_fraction=self._v_w / self._v_inner,
            tank_air_pressure_pa=self.tank.air_pressure_pa(self._v_w, self._air),
            sea_pressure_pa=self._sea_pressure(z), net_buoyancy_kg=d_b,
            total_mass_kg=self._m_dry + m_w, water_density_kgpm3=rho,
            water_flow_kgps=water_flow_kgps, pump_power_w=pump_power_w,
            pump_energy_j=self._pump_energy, valve_energy_j=self._valve_energy,
            relief_valve_open=vented, on_surface=z <= self._awash, on_floor=on_floor,
            flow_pulses=self.flow_sensor.pulses,
            drop_weight_released=self.drop_weight_released,
            drop_weight_release_t_s=self._release_t)

    # ------------------------------------------------------------------ sensors
    def sensor_voltage_v(self) -> float:
        """Pressure transducer output [V] at the present depth, noise (and faults) included."""
        p = self._sea_pressure(self._z)
        if self.faults is not None and self.faults.sensor_faulty:
            return self.faults.transducer_voltage_v(self.transducer, p, self._density(self._z),
                                                    self._g, self.rng)
        return self.transducer.voltage_v(p, self.rng)

    def sensor_ideal_voltage_v(self) -> float:
        """Noise-free transducer output [V] (faults included: a frozen, biased sensor) for
        a stage that adds its own per-conversion noise (the HIL bridge)."""
        p = self._sea_pressure(self._z)
        if self.faults is not None and self.faults.sensor_faulty:
            return self.faults.transducer_voltage_v(self.transducer, p, self._density(self._z),
                                                    self._g, None, noise=False)
        return self.transducer.ideal_voltage_v(p)

    def sensor_adc_counts(self) -> float:
        """analogRead of the transducer (eq. 8), oversampled as the profile says."""
        if self.faults is not None and self.faults.sensor_faulty:
            t = self.transducer
            total = 0
            for _ in range(t.oversample):
                total += voltage_to_adc_counts(self.sensor_voltage_v(), t.adc_vref_v, t.adc_bits)
            return total / t.oversample if t.oversample > 1 else total
        return self.transducer.adc_counts(self._sea_pressure(self._z), self.rng)

    @property
    def air_content(self) -> float:
        """K = p V_air^n of the cushion (drops when the relief valve vents)."""
        return self._air
