"""Closed-loop scenario simulation: the real plant, the Uno's oversampled reading, the
driver's sensor conversion and allocator, and the depth controller's own logic
(vbs_control.depth_loop.DepthLoop: the node's code paths, goals, idles, cancels), at the
node's rates, with disturbances. It composes all three layers below (vbs_sim, vbs_drivers,
vbs_control), so it lives here.

Loop per control period (the telemetry period, 0.1 s by default):
  plant (vbs_sim.Plant, RK4 at plant_dt_s) -> ADC counts (mean of ``oversample``
  conversions, the sim Uno's 16 by default) + flow pulses (vbs_sim.sensors)
  -> the driver's conversion (vbs_drivers.telemetry: eq. 8-11, flow integration)
  -> DepthLoop.on_tank / on_depth (the estimator from its first sample, the mode and goal
  logic, the controller) -> BallastRequest -> BallastAllocator (interlocks, pump curve,
  valve sequencing) with the driver's drain-path proof in front of it
  (vbs_drivers.pump_proof, called as vbs_drivers.driver_core calls it: no fill past neutral
  unless the drain path moved water in the last 10 s, else the 18 g proof pulse and its
  refill first) -> ActuatorCommand held on the plant for the next period. The driver's
  failsafes, no-return interlock and drop weight are not in here (tests/driver_rig.py runs
  the whole DriverCore).
A mission is a list of timed ``Action``s (goal, cancel, idle, setpoint, emergency) given to
the loop exactly as the node gives it the action server's requests; ``run_scenario`` is
the one-goal case (a goal at ``idle_s`` after start-up: 0 = the bench's classic dive).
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
from vbs_control.depth_loop import (
    CMD_EMERGENCY,
    CMD_IDLE,
    CMD_MASS_STEP,
    MODE_EMERGENCY,
    MODE_IDLE,
    DepthLoop,
)
from vbs_control.metrics import LegMetrics, leg_metrics
from vbs_control.model import VehicleModel
from vbs_control.step_ramp import PulseReport
from vbs_drivers.allocator import BallastAllocator, BallastRequest, Mode
from vbs_drivers.interlocks import PUMP_UNPROVEN, TankReading
from vbs_drivers.limits import DriverLimits
from vbs_drivers.nodes import driver_params
from vbs_drivers.pulses import pulse_phases
from vbs_drivers.pump_proof import DrainProof, PumpProofConfig
from vbs_drivers.telemetry import FlowIntegrator, RawTelemetry, TelemetryConverter, sensor_model
from vbs_sim.calibration import Calibration
from vbs_sim.disturbance import Disturbance
from vbs_sim.nodes import plant_params
from vbs_sim.parameters import defaults
from vbs_sim.plant import Plant
from vbs_sim.profile import VehicleProfile, load_profile

from vbs_control import goal_events as ge

FRESH_WATER_DENSITY_KGPM3 = 1000.0   # [kg/m^3] fresh water at ~4-20 degC
# conversions per reading of the graph's sim Uno (the plant node's default)
OVERSAMPLE = defaults(plant_params.PARAMETERS)["uno_oversample"]
PROOF_HOLD = BallastRequest(Mode.IDLE)   # the driver's hold while its proof runs (driver_core)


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
    idle_s: float = 0.0                    # at the surface (or start depth) before the goal [s]
    oversample: int = OVERSAMPLE           # conversions per reading (the sim Uno's)
    first_frame_zero: bool = False         # the first frame carries 0 ADC counts (-19.9 m)
    energy_mode: int = ge.ENERGY_MODE_DEFAULT


@dataclass(frozen=True)
class Action:
    """One command to the loop at t_s: "goal" (spec), "cancel" (the active goal), "idle",
    "emergency", "setpoint" (depth_m)."""

    t_s: float
    kind: str
    spec: ge.GoalSpec | None = None
    depth_m: float = 0.0
    goal_id: str = ""


class LegSequence:
    """A ``script`` for simulate: GoToDepth legs (depth [m], hold [s]) one after the other,
    each sent when the last one succeeds (its hold done), as the mission node sends a
    mission's legs (tolerance ``tolerance_m``). ``starts``: each leg's start time [s]."""

    def __init__(self, legs: list[tuple[float, float]], tolerance_m: float = 0.5,
                 leg_timeout_s: float = 900.0):
        self.legs, self.tolerance_m, self.timeout_s = list(legs), tolerance_m, leg_timeout_s
        self.starts: list[float] = []

    def poll(self, t_s, loop, state, events) -> list[Action]:
        done = any(ev.event == ge.EVENT_SUCCEEDED and ev.goal_id == f"leg{len(self.starts) - 1}"
                   for ev in events)
        if (self.starts and not done) or len(self.starts) >= len(self.legs):
            return []
        depth_m, hold_s = self.legs[len(self.starts)]
        self.starts.append(t_s)
        return [Action(t_s, "goal", ge.GoalSpec(depth_m, hold_s, self.tolerance_m,
                                                self.timeout_s),
                       goal_id=f"leg{len(self.starts) - 1}")]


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
    results: dict = None           # goal id -> vbs_control.goal_events.GoalResult
    events: list = None            # every GoalEvent in order
    estimated_bias_kg: np.ndarray = None
    phase: list = None
    pump_energy_j: np.ndarray = None   # cumulative (the plant's truth) [J]
    est_net_buoyancy_kg: np.ndarray = None   # the controller's estimate [kg]
    est_water_mass_kg: np.ndarray = None     # the controller's estimate [kg]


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


def _apply(loop: DepthLoop, action: Action, n_goals: int) -> str:
    if action.kind == "goal":
        gid = action.goal_id or f"g{n_goals}"
        reason = loop.start_goal(gid, action.spec)
        return "" if reason else gid
    if action.kind == "cancel":
        if loop.goal is not None:
            loop.cancel_goal(loop.goal.goal_id)
    elif action.kind == "idle":
        loop.set_mode(MODE_IDLE)
    elif action.kind == "emergency":
        loop.set_mode(MODE_EMERGENCY)
    elif action.kind == "setpoint":
        loop.set_setpoint(action.depth_m)
    else:
        raise ValueError(f"closed_loop: unknown action {action.kind!r}")
    return ""


def simulate(actions: list[Action], duration_s: float, scn: Scenario | None = None,
             controller: str = "cascaded_pid", *, profile_name: str = "standalone_vbs",
             period_s: float = 0.1, plant_dt_s: float = 0.1,
             floor_depth_m: float | None = None, controller_overrides: dict | None = None,
             estimator_overrides: dict | None = None, loop_config=None,
             leg_target_m: float | None = None, leg_start_s: float = 0.0,
             script=None) -> ScenarioRun:
    """Run ``actions`` (sorted by time) on the closed loop for duration_s; the plant starts
    at rest and neutral at scn.start_depth_m. ``metrics`` is the leg from leg_start_s with
    target leg_target_m (default: the last goal's). ``script``: an object whose
    ``poll(t_s, loop, plant_state, new_events) -> list[Action]`` is asked every period
    for more actions (a mission that reacts to arrivals); it may set ``script.done``."""
    scn = scn or Scenario("mission", 0.0, 0.0)
    nominal, true = _profiles(scn, profile_name)
    if floor_depth_m is not None:
        true = load_profile(profile_name, {**({"sea.density_kgpm3": true.sea.density_kgpm3}),
                                           "sea.floor_depth_m": floor_depth_m})
    model = VehicleModel.from_profile(nominal, mass_scale=scn.mass_scale,
                                      drag_scale=scn.drag_scale)
    overrides = dict(controller_overrides or {})
    if floor_depth_m is not None:
        overrides.setdefault("floor_depth_m", floor_depth_m)
    loop = DepthLoop(nominal, controller, control=overrides, model=model,
                     estimator=dict(estimator_overrides or {}), config=loop_config)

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
    proof = DrainProof(PumpProofConfig(), alloc, nominal.neutral_water_mass_kg,
                       limits.tank_empty_water_mass_kg)
    accepted = PROOF_HOLD                      # the last request the allocator accepted

    n = int(round(duration_s / period_s))
    sub = max(1, int(round(period_s / plant_dt_s)))
    h = period_s / sub
    cols = {k: np.empty(n) for k in ("t", "z", "ref", "ez", "ew", "w", "u", "mw", "b", "p",
                                     "fv", "dv", "pt", "bias", "e", "eb", "emw")}
    phases: list[str] = []
    pending = sorted(actions, key=lambda a: a.t_s)
    events: list = []
    cmd = None
    outputs = (0, False, False)   # what the Uno's outputs did over the last period (telemetry)
    pulse_queue: list = []
    seq = 0
    n_goals = 0
    energy = 0.0
    goal_targets: list[float] = []
    n_events_seen = 0
    for i in range(n):
        st = plant.state
        if script is not None:
            pending.extend(script.poll(st.t_s, loop, st, events[n_events_seen:]))
            n_events_seen = len(events)
            pending.sort(key=lambda a: a.t_s)
            if getattr(script, "done", False):
                n = i
                break
        while pending and pending[0].t_s <= st.t_s + 1e-9:
            action = pending.pop(0)
            if action.kind == "goal":
                n_goals += 1
                if _apply(loop, action, n_goals):
                    goal_targets.append(action.spec.target_depth_m)
            else:
                _apply(loop, action, n_goals)
        counts = 0.0 if (i == 0 and scn.first_frame_zero) else float(np.mean(
            [plant.sensor_adc_counts() for _ in range(scn.oversample)]))
        frame = RawTelemetry(stamp_s=st.t_s, seq=seq, uno_time_ms=int(st.t_s * 1000),
                             pressure_adc=counts, pressure_adc_samples=scn.oversample,
                             flow_pulses=st.flow_pulses,
                             pump_pwm=255 if outputs[0] else 0, pump_direction=outputs[0],
                             fill_valve_open=outputs[1], drain_valve_open=outputs[2],
                             failsafe_active=False, rejected_commands=0,
                             pulse_state=int(bool(pulse_queue)))
        seq += 1
        pressure, tank = conv.convert(frame)
        # the graph's order: the driver publishes a frame's depth, then its tank count; the
        # controller answers the depth at once (the count is the next period's news)
        command = loop.on_depth(st.t_s, pressure.depth_m, pressure.depth_variance_m2)
        loop.on_tank(tank.water_mass_kg, tank.water_mass_variance_kg2, st.t_s)
        events.extend(loop.pop_events())
        if command.mode == CMD_EMERGENCY:
            request = BallastRequest(Mode.EMERGENCY_SURFACE)
        elif command.mode == CMD_IDLE:
            request = BallastRequest(Mode.IDLE)
        elif command.mode == CMD_MASS_STEP:
            request = BallastRequest(Mode.MASS_STEP, mass_step_kg=command.mass_step_kg,
                                     step_id=command.step_id)
        else:
            request = BallastRequest(Mode.RATE, rate_kg_s=command.rate_kg_s)
        # the driver's proof as vbs_drivers.driver_core runs it: the frame, the allowance,
        # a hold while wanted or running, its pulse started once the valves have settled
        proof.on_frame(frame, flow, pressure.absolute_pa, tank.air_pressure_pa)
        reading = TankReading(tank.water_mass_kg, pressure.absolute_pa, tank.air_pressure_pa,
                              proof_allowance_kg=proof.allowance_kg(
                                  st.t_s, tank.water_mass_kg, pressure.depth_m))
        if not alloc.submit(request):
            accepted = request
        alloc.force(PROOF_HOLD if proof.forcing else accepted)
        cmd, limited = alloc.update(reading, st.t_s)
        if limited == PUMP_UNPROVEN:
            proof.want(st.t_s)
        elif proof.forcing:
            proof.start(st.t_s, reading, flow, pressure.depth_m, request)
        pulse = alloc.take_pulse()
        if pulse is not None:                  # the Uno times it in ms (vbs_drivers.pulses)
            proof.on_pulse(pulse, st.t_s, reading, flow, pressure.depth_m)
            pulse_queue = list(pulse_phases(pulse))
        if cmd.pump_direction or cmd.fill_valve_open or cmd.drain_valve_open:
            pulse_queue = []                   # a non-idle command cancels a running pulse
        status = alloc.status
        loop.on_actuators(energy, (cmd.pump_voltage_v, cmd.pump_direction,
                                   cmd.fill_valve_open, cmd.drain_valve_open),
                          status.last_step_id or 0, PulseReport(
                              status.pulses_started, status.pulse_mass_kg,
                              status.pulse_flow_start_s, status.pulse_flow_s), st.t_s)
        plant_cmd = cmd
        power = 0.0
        fill_seen, drain_seen = cmd.fill_valve_open, cmd.drain_valve_open
        pump_seen = cmd.pump_direction
        for _ in range(sub):
            left = h
            while pulse_queue and left > 1e-12:     # pulse phases first, at their timing
                dur, phase_cmd = pulse_queue[0]
                step = min(dur, left)
                s2 = plant.step(step, phase_cmd)
                power += s2.pump_power_w * step / period_s
                fill_seen |= phase_cmd.fill_valve_open
                drain_seen |= phase_cmd.drain_valve_open
                pump_seen = pump_seen or phase_cmd.pump_direction
                left -= step
                if dur - step > 1e-12:
                    pulse_queue[0] = (dur - step, phase_cmd)
                else:
                    pulse_queue.pop(0)
            if left > 1e-12:
                s2 = plant.step(left, plant_cmd)
                power += s2.pump_power_w * left / period_s
            # the sequencer's settle time is shorter than a period: re-evaluate mid-period
            plant_cmd, _ = alloc.update(reading, s2.t_s)
        energy += power * period_s
        cmd = plant_cmd
        outputs = (pump_seen or cmd.pump_direction, bool(fill_seen), bool(drain_seen))
        s2 = plant.state
        e = loop.estimator.state
        out = loop.last_output
        row = (s2.t_s, s2.depth_m, out.reference_depth_m if out else math.nan, e.depth_m,
               e.velocity_mps, s2.heave_velocity_mps, command.rate_kg_s, s2.water_mass_kg,
               s2.net_buoyancy_kg, power, float(fill_seen or cmd.fill_valve_open),
               float(drain_seen or cmd.drain_valve_open), s2.tank_air_pressure_pa,
               e.buoyancy_bias_kg,
               energy, e.net_buoyancy_kg, e.water_mass_kg)
        for key, value in zip(cols, row, strict=True):
            cols[key][i] = value
        phases.append(loop.phase)
    cols = {k: v[:n] for k, v in cols.items()}
    target = leg_target_m if leg_target_m is not None else (
        goal_targets[-1] if goal_targets else scn.target_depth_m)
    target = loop._clip(target)[0]
    setpoint = np.full(n, float(target))
    sel = cols["t"] >= leg_start_s - 1e-9
    metrics = leg_metrics(cols["t"][sel], cols["z"][sel], setpoint[sel],
                          pump_power_w=cols["p"][sel], fill_valve=cols["fv"][sel],
                          drain_valve=cols["dv"][sel], tank_pressure_pa=cols["pt"][sel])
    return ScenarioRun(scn, controller, cols["t"], cols["z"], setpoint, cols["ref"], cols["ez"],
                       cols["ew"], cols["w"], cols["u"], cols["mw"], cols["b"], cols["p"],
                       cols["fv"], cols["dv"], cols["pt"], metrics, _results(loop), events,
                       cols["bias"], phases, cols["e"], cols["eb"], cols["emw"])


def _results(loop: DepthLoop) -> dict:
    """Finished goals' results, and the running one's so far (outcome EVENT_ACCEPTED)."""
    results = dict(loop.results)
    active = loop.active_result()
    if active is not None:
        results[active.goal_id] = active
    return results


def run_scenario(scn: Scenario, controller: str = "cascaded_pid", *,
                 profile_name: str = "standalone_vbs", duration_s: float | None = None,
                 period_s: float = 0.1, plant_dt_s: float = 0.1,
                 safe_mode_at_s: float | None = None, floor_depth_m: float | None = None,
                 controller_overrides: dict | None = None,
                 estimator_overrides: dict | None = None, loop_config=None) -> ScenarioRun:
    """One leg: the plant at rest and neutral at start_depth_m, idle (the loop running,
    ballast held) for scn.idle_s, then a GoToDepth goal to target_depth_m (tolerance 0.5 m,
    held until the end). Metrics from the goal's start. ``loop_config``: the loop's own
    parameters (vbs_control.loop_config.LoopConfig, e.g. max_stop_distance_m)."""
    _, true = _profiles(scn, profile_name)
    if duration_s is None:
        duration_s = scn.idle_s + 1.6 * _bound_time_s(
            profile_name, true.sea.density_kgpm3, scn.start_depth_m,
            scn.target_depth_m) + scn.hold_s
    spec = ge.GoalSpec(scn.target_depth_m, hold_time_s=1e6, tolerance_m=0.5, timeout_s=1e6,
                       energy_mode=scn.energy_mode)
    actions = [Action(scn.idle_s, "goal", spec, goal_id="goal")]
    if safe_mode_at_s is not None:
        actions.append(Action(safe_mode_at_s, "emergency"))
    return simulate(actions, duration_s, scn, controller, profile_name=profile_name,
                    period_s=period_s, plant_dt_s=plant_dt_s, floor_depth_m=floor_depth_m,
                    controller_overrides=controller_overrides,
                    estimator_overrides=estimator_overrides, loop_config=loop_config,
                    leg_start_s=scn.idle_s)
