"""The graph's data path in one process, for tests (no ROS): vbs_sim's Plant behind the sim
backend's Uno twin (vbs_sim.simulated_uno: pulses timed to the millisecond, the signed flow
count), the real DriverCore answering every frame as the driver node does, and an optional
controller (vbs_control.depth_loop.DepthLoop, the depth_controller node's logic) answering
each depth as the node does, in lockstep as the nodes run it. Frames at 10 Hz, the physics
split at the Uno's pulse edges (vbs_sim.uno_stage.advance_plant).

``Rig`` is the plant, the twin and the driver; ``LoopController`` adds the controller, with
a mission of (depth_m, hold_s) legs; ``run_mission`` runs a dive with a fault schedule and
reports what the vehicle did (vbs_bringup.closed_loop drives the allocator and the drain-path
proof alone, without the driver's failsafes, no-return interlock and release policy: these
tests need the whole driver).
Used by tests/test_pump_proof.py and tests/test_drop_weight.py."""
from __future__ import annotations

from dataclasses import dataclass, field

from vbs_control.depth_loop import CMD_EMERGENCY, CMD_IDLE, CMD_MASS_STEP, DepthLoop
from vbs_control.goal_events import EVENT_SUCCEEDED, GoalSpec
from vbs_control.step_ramp import PulseReport
from vbs_drivers.allocator import BallastRequest, Mode
from vbs_drivers.driver_core import NS_PER_S, DriverCore
from vbs_drivers.driver_outputs import StampedCommand
from vbs_drivers.nodes.driver_params import CHECKS, PARAMETERS
from vbs_drivers.telemetry import RawTelemetry
from vbs_sim.calibration import Calibration
from vbs_sim.faults import Fault, PlantFaults, schedule_from_list
from vbs_sim.parameters import validate
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile
from vbs_sim.simulated_uno import SimulatedUno, UnoConfig
from vbs_sim.uno_stage import advance_plant

PROFILE = load_profile("standalone_vbs")
OWNER = "/vbs/depth_controller"
FRAME_S = 0.1          # [s] the plant node's 10 Hz frames
PHYSICS_DT_S = 0.02    # [s] (the node's 0.01 s; pulse edges split it either way)


@dataclass
class Rig:
    depth_m: float = 30.0
    water_kg: float | None = 2.5      # None: the profile's initial water
    params: dict = field(default_factory=dict)
    seed: int = 3
    faults: list | None = None        # a vbs_sim.faults schedule (a mission's ``faults:``)

    def __post_init__(self):
        self.plant = Plant(PROFILE, initial_depth_m=self.depth_m,
                           initial_water_mass_kg=self.water_kg, seed=self.seed,
                           faults=PlantFaults(schedule_from_list(self.faults)))
        self.uno = SimulatedUno(UnoConfig(), self.plant)
        water = {} if self.water_kg is None else {"initial_water_mass_kg": self.water_kg}
        values = validate(PARAMETERS, {**water, **self.params}, CHECKS)
        self.core = DriverCore(PROFILE, values, Calibration(), wall_clock=lambda: self.t_s)
        self.t_s = 0.0
        self.outputs = []          # TelemetryOutput per frame
        self.events: list[tuple[float, str]] = []
        self.max_depth_m = self.plant.state.depth_m
        self.pulses_sent = 0
        self.uno.sample(self.plant, 0.0)

    def fault(self, kind: str) -> None:
        self.plant.faults.inject(Fault(kind))

    def send(self, sc: StampedCommand | None) -> None:
        """What the driver node publishes and the plant node gives its Uno (valves first)."""
        if sc is None:
            return
        cmd, pulse = sc.command, sc.pulse
        pump = (cmd.pump_direction, cmd.pump_voltage_v, 0)
        valves = (cmd.fill_valve_open, cmd.drain_valve_open, 0)
        if pulse is not None and pulse.voltage_v > 0.0:
            pump = (pulse.direction, pulse.voltage_v, pulse.duration_ms)
        elif pulse is not None:
            valves = (pulse.direction > 0, pulse.direction < 0, pulse.duration_ms)
        self.pulses_sent += pulse is not None
        self.uno.command_valves(valves[0], valves[1], self.t_s, valves[2])
        if cmd.release_drop_weight:
            self.uno.command_drop_weight(self.t_s)
        self.uno.command_pump(pump[0], pump[1], self.t_s, pump[2])

    def step(self, request: BallastRequest | None = None, controller=None):
        """One frame: telemetry -> driver -> (controller -> driver) -> physics."""
        fields = self.uno.telemetry_fields(self.plant)
        frame = RawTelemetry(stamp_s=self.t_s, stamp_ns=int(round(self.t_s * NS_PER_S)),
                             **fields)
        out = self.core.on_telemetry(frame)
        self.outputs.append(out)
        self.send(out.command)
        if controller is not None:
            request = controller(self, out)
        if request is not None:
            self.send(self.core.on_ballast(request, frame.exact_stamp_ns, OWNER, [OWNER]))
        self.events.extend((self.t_s, e) for e in self.core.take_events())
        advance_plant(self.plant, self.uno, self.t_s, FRAME_S, PHYSICS_DT_S)
        self.t_s += FRAME_S
        self.uno.sample(self.plant, FRAME_S)
        self.max_depth_m = max(self.max_depth_m, self.plant.state.depth_m)
        return out

    def run(self, seconds: float, request: BallastRequest | None = None, controller=None,
            until=None):
        out = None
        for _ in range(int(round(seconds / FRAME_S))):
            out = self.step(request, controller)
            if until is not None and until(self, out):
                break
        return out


def fill(rate_kg_s: float = 0.07) -> BallastRequest:
    return BallastRequest(Mode.RATE, rate_kg_s=rate_kg_s)


def step_request(mass_kg: float, step_id: int) -> BallastRequest:
    return BallastRequest(Mode.MASS_STEP, mass_step_kg=mass_kg, step_id=step_id)


class LoopController:
    """The depth_controller node's logic (vbs_control.depth_loop.DepthLoop) on the driver's
    outputs: tank, actuators/state, then depth; its command as the node maps it."""

    def __init__(self, strategy: str = "cascaded_pid", legs: list | None = None):
        self.loop = DepthLoop(PROFILE, strategy)
        self.legs = list(legs or [])      # (depth_m, hold_s): the next goal once one succeeds
        self.legs_done = 0

    def goal(self, target_m: float, goal_id: str = "g", hold_s: float = 1e6) -> None:
        self.loop.start_goal(goal_id, GoalSpec(target_m, hold_time_s=hold_s, tolerance_m=0.5,
                                               timeout_s=1e6))

    def _next_leg(self) -> None:
        for ev in self.loop.pop_events():
            if ev.event == EVENT_SUCCEEDED and self.legs_done + 1 < len(self.legs):
                self.legs_done += 1
                depth_m, hold_s = self.legs[self.legs_done]
                self.goal(depth_m, f"leg{self.legs_done}", hold_s)

    def __call__(self, rig: Rig, out) -> BallastRequest | None:
        if not out.pressure_valid:
            return None
        a = out.actuators
        self.loop.on_tank(out.tank.water_mass_kg, out.tank.water_mass_variance_kg2, rig.t_s)
        self.loop.on_actuators(a.pump_energy_j, (a.command.pump_voltage_v,
                                                 a.command.pump_direction,
                                                 a.command.fill_valve_open,
                                                 a.command.drain_valve_open),
                               a.last_step_id, PulseReport(
                                   a.pulses_started, a.pulse_mass_kg, a.pulse_flow_start_s,
                                   a.pulse_flow_s), rig.t_s)
        cmd = self.loop.on_depth(rig.t_s, out.pressure.depth_m, out.pressure.depth_variance_m2)
        self._next_leg()
        if cmd.mode == CMD_EMERGENCY:
            return BallastRequest(Mode.EMERGENCY_SURFACE)
        if cmd.mode == CMD_IDLE:
            return BallastRequest(Mode.IDLE)
        if cmd.mode == CMD_MASS_STEP:
            return step_request(cmd.mass_step_kg, cmd.step_id)
        return BallastRequest(Mode.RATE, rate_kg_s=cmd.rate_kg_s)


@dataclass
class MissionRun:
    depth_m: list          # true depth a frame [m]
    released_t_s: float    # when the plant lost the drop weight, nan while attached [s]
    reason: str            # the driver's release reason ("" while attached)
    min_margin_m: float    # smallest no-return margin the driver reported [m]
    legs_done: int         # legs after the first that were started

    @property
    def max_depth_m(self) -> float:
        return max(self.depth_m)


def run_mission(legs: list[tuple[float, float]], duration_s: float,
                faults: list[dict] | None = None, seed: int = 3) -> MissionRun:
    """A dive from the surface: the legs one after the other, the fault schedule on the plant;
    the driver counts its water from its start, as the launcher's sim graph does."""
    rig = Rig(0.0, None, {"initial_water_at": "driver_start"}, seed, faults)
    ctl = LoopController(legs=legs)
    ctl.goal(legs[0][0], "leg0", legs[0][1])
    depth, margin = [], float("inf")
    for _ in range(int(round(duration_s / FRAME_S))):
        rig.step(controller=ctl)
        depth.append(rig.plant.state.depth_m)
        margin = min(margin, rig.core.recovery.state.margin_m)
    released = rig.plant.state.drop_weight_release_t_s if rig.plant.drop_weight_released \
        else float("nan")
    return MissionRun(depth, released, rig.core.drop_weight.reason, margin, ctl.legs_done)
