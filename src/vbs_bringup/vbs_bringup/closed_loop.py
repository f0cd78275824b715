"""Closed-loop scenario simulation: the real plant, the driver's sensor conversion and
allocator, the estimator and a controller, at the node's rates, with disturbances. It
composes all three layers below (vbs_sim, vbs_drivers, vbs_control), so it lives here.

Loop per control period (the telemetry period, 0.1 s by default):
  plant (vbs_sim.Plant, RK4 at plant_dt_s) -> ADC counts + flow pulses (vbs_sim.sensors)
  -> the driver's conversion (vbs_drivers.telemetry: eq. 8-11, flow integration)
  -> DepthEstimator (predict with the commanded rate, update with depth and water mass)
  -> controller.update -> BallastRequest -> BallastAllocator (interlocks, pump curve,
  valve sequencing) -> ActuatorCommand held on the plant for the next period.
Disturbances the plant gets (through its public hook, vbs_sim.disturbance) and the
controller does not know: a density change at a given time, a vertical force (a current-like
drag pulse), sensor noise scaling; the controller's model may be wrong in mass and drag
(scales), and the water may be fresh. The driver's conversion starts from the driver node's
default parameters (initial water-mass uncertainty, flow-pulse error) and no calibration
file.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from vbs_control.bounds import min_time_between_depths
from vbs_control.controllers import make_controller
from vbs_control.controllers.base import PHASE_SAFE
from vbs_control.estimator import DepthEstimator
from vbs_control.metrics import LegMetrics, leg_metrics
from vbs_control.model import VehicleModel
from vbs_drivers.allocator import BallastAllocator, BallastRequest, Mode
from vbs_drivers.driver_core import sensor_model
from vbs_drivers.interlocks import TankReading
from vbs_drivers.limits import DriverLimits
from vbs_drivers.nodes import driver_params
from vbs_drivers.telemetry import FlowIntegrator, RawTelemetry, TelemetryConverter
from vbs_sim.calibration import Calibration
from vbs_sim.disturbance import Disturbance
from vbs_sim.parameters import defaults
from vbs_sim.plant import Plant
from vbs_sim.profile import VehicleProfile, load_profile

FRESH_WATER_DENSITY_KGPM3 = 1000.0   # [kg/m^3] fresh water at ~4-20 degC


@dataclass(frozen=True)
class Scenario:
    name: str
    start_depth_m: float
    target_depth_m: float
    water: str = "sea"                     # "sea" (profile) | "fresh" (everyone knows it)
    density_change_kgpm3: float = 0.0      # step of the true density ...
    density_change_time_s: float = 0.0     # ... at this time [s] (unknown to the controller)
    mass_scale: float = 1.0                # controller model mass / true mass
    drag_scale: float = 1.0                # controller model C_D / true C_D
    noise_scale: float = 1.0               # transducer noise x this
    disturbance_force_n: float = 0.0       # amplitude of a vertical force (+ down) [N]
    disturbance_period_s: float = 60.0     # its period (a sinusoid) [s]
    hold_s: float = 120.0                  # simulated time after the bound's arrival [s]
    seed: int = 1


@dataclass
class ScenarioRun:
    scenario: Scenario
    controller: str
    t_s: np.ndarray
    depth_m: np.ndarray            # true depth
    setpoint_m: np.ndarray
    reference_m: np.ndarray
    est_depth_m: np.ndarray
    est_velocity_mps: np.ndarray
    true_velocity_mps: np.ndarray
    rate_cmd_kg_s: np.ndarray
    water_mass_kg: np.ndarray
    net_buoyancy_kg: np.ndarray
    pump_power_w: np.ndarray
    fill_valve: np.ndarray
    drain_valve: np.ndarray
    tank_pressure_pa: np.ndarray
    metrics: LegMetrics


class ScenarioDisturbance(Disturbance):
    """The scenario's sea: the density steps by ``density_change_kgpm3`` at
    ``density_change_time_s`` (acting on buoyancy, drag and inflow density) and, while the
    hull is submerged, a vertical force ``disturbance_force_n`` sin(2 pi t / period)."""

    def __init__(self, scn: Scenario):
        self.scn = scn

    def density_kgpm3(self, t_s: float, depth_m: float, nominal_kgpm3: float) -> float:
        scn = self.scn
        if scn.density_change_kgpm3 and t_s >= scn.density_change_time_s:
            return nominal_kgpm3 + scn.density_change_kgpm3
        return nominal_kgpm3

    def force_n(self, t_s: float, depth_m: float, velocity_mps: float) -> float:
        scn = self.scn
        if depth_m <= 0.0 or scn.disturbance_force_n == 0.0:
            return 0.0
        phase = 2.0 * math.pi * t_s / scn.disturbance_period_s
        return scn.disturbance_force_n * math.sin(phase)


@functools.lru_cache(maxsize=64)
def _bound_time_s(profile_name: str, density_kgpm3: float, start_m: float,
                  target_m: float) -> float:
    """Time-optimal move-and-stop time on the true plant (cached: the shooting costs more
    than a closed-loop run and the bench asks for the same legs again and again)."""
    prof = load_profile(profile_name, {"sea.density_kgpm3": density_kgpm3})
    return min_time_between_depths(VehicleModel.from_profile(prof), start_m, target_m).time_s


def _profiles(scn: Scenario, profile_name: str) -> tuple[VehicleProfile, VehicleProfile]:
    overrides = {}
    if scn.water == "fresh":
        overrides["sea.density_kgpm3"] = FRESH_WATER_DENSITY_KGPM3
    elif scn.water != "sea":
        raise ValueError(f"scenario {scn.name}: water must be 'sea' or 'fresh', got {scn.water}")
    nominal = load_profile(profile_name, overrides or None)
    true_overrides = dict(overrides)
    if scn.noise_scale != 1.0:
        true_overrides["sensor.transducer.noise_std_v"] = (
            nominal.sensor.transducer.noise_std_v * scn.noise_scale)
    true = load_profile(profile_name, true_overrides or None)
    return nominal, true


def run_scenario(scn: Scenario, controller: str = "cascaded_pid", *,
                 profile_name: str = "standalone_vbs", duration_s: float | None = None,
                 period_s: float = 0.1, plant_dt_s: float = 0.1,
                 safe_mode_at_s: float | None = None, floor_depth_m: float | None = None,
                 controller_overrides: dict | None = None,
                 estimator_overrides: dict | None = None) -> ScenarioRun:
    """Simulate one leg (start at rest, neutral, at start_depth_m; setpoint target_depth_m)."""
    nominal, true = _profiles(scn, profile_name)
    if floor_depth_m is not None:
        true = load_profile(profile_name, {**({"sea.density_kgpm3": true.sea.density_kgpm3}),
                                           "sea.floor_depth_m": floor_depth_m})
    if duration_s is None:
        duration_s = 1.6 * _bound_time_s(profile_name, true.sea.density_kgpm3,
                                         scn.start_depth_m, scn.target_depth_m) + scn.hold_s
    model = VehicleModel.from_profile(nominal, mass_scale=scn.mass_scale,
                                      drag_scale=scn.drag_scale)
    est_cfg = dict(estimator_overrides or {})   # EstimatorConfig's defaults otherwise
    overrides = dict(controller_overrides or {})
    if floor_depth_m is not None:
        overrides.setdefault("floor_depth_m", floor_depth_m)
    ctrl = make_controller(controller, nominal, model=model, **overrides)

    w0 = true.neutral_water_mass_kg
    plant = Plant(true, initial_depth_m=scn.start_depth_m, initial_water_mass_kg=w0,
                  seed=scn.seed, disturbance=ScenarioDisturbance(scn))
    limits = DriverLimits.from_profile(nominal)
    alloc = BallastAllocator(nominal, limits=limits)
    smodel = sensor_model(nominal, limits, Calibration())   # no calibration file
    driver = defaults(driver_params.PARAMETERS)
    flow = FlowIntegrator(smodel, w0, driver["initial_water_mass_std_kg"] ** 2,
                          driver["flow_pulse_sigma_fraction"])
    conv = TelemetryConverter(smodel, flow)
    est = DepthEstimator(model=model, initial_depth_m=scn.start_depth_m,
                         initial_water_mass_kg=w0, **est_cfg)
    ctrl.reset(scn.start_depth_m)

    n = int(round(duration_s / period_s))
    sub = max(1, int(round(period_s / plant_dt_s)))
    h = period_s / sub
    cols = {k: np.empty(n) for k in ("t", "z", "ref", "ez", "ew", "w", "u", "mw", "b", "p",
                                     "fv", "dv", "pt")}
    cmd = plant_cmd = None
    rate_cmd = 0.0
    seq = 0
    for i in range(n):
        st = plant.state
        frame = RawTelemetry(stamp_s=st.t_s, seq=seq, uno_time_ms=int(st.t_s * 1000),
                             pressure_adc=plant.sensor_adc_counts(),
                             pressure_adc_samples=true.sensor.adc.oversample,
                             flow_pulses=st.flow_pulses,
                             pump_pwm=0, pump_direction=cmd.pump_direction if cmd else 0,
                             fill_valve_open=bool(cmd and cmd.fill_valve_open),
                             drain_valve_open=bool(cmd and cmd.drain_valve_open),
                             failsafe_active=False, rejected_commands=0)
        seq += 1
        pressure, tank = conv.convert(frame)
        est.predict(period_s if i else 0.0, rate_cmd)
        est.update_depth(pressure.depth_m, max(pressure.depth_variance_m2, 1e-6))
        est.update_water_mass(tank.water_mass_kg, max(tank.water_mass_variance_kg2, 1e-8))
        if safe_mode_at_s is not None and st.t_s >= safe_mode_at_s:
            ctrl.set_safe_mode(True)
        out = ctrl.update(st.t_s, est.state, scn.target_depth_m)
        if out.phase == PHASE_SAFE:
            request = BallastRequest(Mode.EMERGENCY_SURFACE)
        else:
            request = BallastRequest(Mode.RATE, rate_kg_s=out.rate_kg_s)
        reading = TankReading(tank.water_mass_kg, pressure.absolute_pa, tank.air_pressure_pa)
        cmd, _ = alloc.allocate(request, reading, st.t_s)
        rate_cmd = alloc.status.allocated_rate_kg_s
        plant_cmd = cmd
        power = 0.0
        for _ in range(sub):
            s2 = plant.step(h, plant_cmd)
            power += s2.pump_power_w / sub
            # the sequencer's settle time is shorter than a period: re-evaluate mid-period
            plant_cmd, _ = alloc.update(reading, s2.t_s)
        cmd = plant_cmd
        s2 = plant.state
        e = est.state
        row = (s2.t_s, s2.depth_m, out.reference_depth_m, e.depth_m, e.velocity_mps,
               s2.heave_velocity_mps, out.rate_kg_s, s2.water_mass_kg, s2.net_buoyancy_kg,
               power, float(cmd.fill_valve_open), float(cmd.drain_valve_open),
               s2.tank_air_pressure_pa)
        for key, value in zip(cols, row, strict=True):
            cols[key][i] = value
    setpoint = np.full(n, float(scn.target_depth_m))
    metrics = leg_metrics(cols["t"], cols["z"], setpoint, pump_power_w=cols["p"],
                          fill_valve=cols["fv"], drain_valve=cols["dv"],
                          tank_pressure_pa=cols["pt"])
    return ScenarioRun(scn, controller, cols["t"], cols["z"], setpoint, cols["ref"], cols["ez"],
                       cols["ew"], cols["w"], cols["u"], cols["mw"], cols["b"], cols["p"],
                       cols["fv"], cols["dv"], cols["pt"], metrics)
