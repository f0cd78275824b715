"""The graph's data path in one process, for tests: plant -> the Uno twin (SimulatedUno) ->
the real DriverCore -> DepthLoop (the controller) -> DriverCore -> the twin -> plant, one
0.1 s frame at a time, as the plant, driver and depth_controller nodes do it in lockstep
(without ROS). A mission is a list of (depth_m, hold_s) legs; faults a vbs_sim.faults
schedule. Used by tests/test_drop_weight.py (vbs_bringup.closed_loop drives the allocator
alone, without the driver's failsafes and its release policy)."""
from __future__ import annotations

from dataclasses import dataclass, field

from vbs_control.depth_loop import CMD_EMERGENCY, CMD_IDLE, CMD_MASS_STEP, DepthLoop
from vbs_control.goal_events import EVENT_SUCCEEDED, GoalSpec
from vbs_drivers.allocator import BallastRequest, Mode
from vbs_drivers.driver_core import DriverCore
from vbs_drivers.nodes import driver_params
from vbs_drivers.telemetry import RawTelemetry
from vbs_sim.calibration import Calibration
from vbs_sim.faults import PlantFaults, schedule_from_list
from vbs_sim.nodes import plant_params
from vbs_sim.parameters import defaults
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile
from vbs_sim.simulated_uno import SimulatedUno, UnoConfig
from vbs_sim.uno_stage import advance_plant

FRAME_S = 0.1
NS = 1_000_000_000


@dataclass
class LoopRun:
    t_s: list = field(default_factory=list)
    depth_m: list = field(default_factory=list)          # true
    released_t_s: float = float("nan")                   # the plant lost the weight
    reason: str = ""                                      # the driver's release reason
    min_margin_m: float = float("inf")                    # smallest no-return margin seen
    legs_done: int = 0

    @property
    def max_depth_m(self) -> float:
        return max(self.depth_m)


def run(legs: list[tuple[float, float]], duration_s: float, faults: list[dict] | None = None,
        profile: str = "standalone_vbs", seed: int = 3) -> LoopRun:
    prof = load_profile(profile)
    plant = Plant(prof, seed=seed,
                  faults=PlantFaults(schedule_from_list(faults)) if faults else None)
    pdef = defaults(plant_params.PARAMETERS)
    uno = SimulatedUno(UnoConfig(oversample=pdef["uno_oversample"]), plant)
    core = DriverCore(prof, {**defaults(driver_params.PARAMETERS), "initial_water_at":
                             "driver_start"}, Calibration(), wall_clock=lambda: plant.state.t_s)
    loop = DepthLoop(prof, "cascaded_pid")
    out = LoopRun()
    leg = 0
    loop.start_goal("leg0", GoalSpec(legs[0][0], hold_time_s=legs[0][1], tolerance_m=0.5,
                                     timeout_s=1e6))
    t = 0.0
    while t < duration_s:
        uno.sample(plant, FRAME_S)
        f = uno.telemetry_fields(plant)
        frame = RawTelemetry(stamp_s=t, stamp_ns=int(round(t * NS)), seq=f["seq"],
                             uno_time_ms=f["uno_time_ms"], pressure_adc=f["pressure_adc"],
                             pressure_adc_samples=f["pressure_adc_samples"],
                             flow_pulses=f["flow_pulses"], pump_pwm=f["pump_pwm"],
                             pump_direction=f["pump_direction"],
                             fill_valve_open=f["fill_valve_open"],
                             drain_valve_open=f["drain_valve_open"],
                             failsafe_active=f["failsafe_active"],
                             rejected_commands=f["rejected_commands"],
                             autonomy_state=f["autonomy_state"], guard_level=f["guard_level"],
                             pulse_state=f["pulse_state"], net_flow_pulses=f["net_flow_pulses"],
                             drop_weight_state=f["drop_weight_state"])
        tel = core.on_telemetry(frame)
        out.min_margin_m = min(out.min_margin_m, core.recovery.state.margin_m)
        sends = [tel.command] if tel.command is not None else []
        if tel.pressure_valid:
            loop.on_tank(tel.tank.water_mass_kg, tel.tank.water_mass_variance_kg2)
            c = loop.on_depth(t, tel.pressure.depth_m, tel.pressure.depth_variance_m2)
            for ev in loop.pop_events():
                if ev.event == EVENT_SUCCEEDED and leg + 1 < len(legs):
                    leg += 1
                    out.legs_done = leg
                    loop.start_goal(f"leg{leg}", GoalSpec(legs[leg][0], legs[leg][1], 0.5,
                                                          1e6))
            request = {CMD_EMERGENCY: BallastRequest(Mode.EMERGENCY_SURFACE),
                       CMD_IDLE: BallastRequest(Mode.IDLE),
                       CMD_MASS_STEP: BallastRequest(Mode.MASS_STEP, mass_step_kg=c.mass_step_kg,
                                                     step_id=c.step_id)}.get(
                c.mode, BallastRequest(Mode.RATE, rate_kg_s=c.rate_kg_s))
            sc = core.on_ballast(request, frame.exact_stamp_ns, "depth_controller", None)
            if sc is not None:
                sends.append(sc)
        for sc in sends:
            cmd, pulse = sc.command, sc.pulse
            pump_ms = pulse.duration_ms if pulse is not None and pulse.voltage_v > 0 else 0
            valve_ms = pulse.duration_ms if pulse is not None and not pulse.voltage_v else 0
            fill, drain = cmd.fill_valve_open, cmd.drain_valve_open
            if valve_ms:
                fill, drain = pulse.direction > 0, pulse.direction < 0
            uno.command_valves(fill, drain, t, valve_ms)
            if cmd.release_drop_weight:
                uno.command_drop_weight(t)
            if pump_ms:
                uno.command_pump(pulse.direction, pulse.voltage_v, t, pump_ms)
            else:
                uno.command_pump(cmd.pump_direction, cmd.pump_voltage_v, t)
        advance_plant(plant, uno, t, FRAME_S, 0.05)
        t = plant.state.t_s
        out.t_s.append(t)
        out.depth_m.append(plant.state.depth_m)
        if plant.drop_weight_released and out.reason == "":
            out.released_t_s, out.reason = plant.state.drop_weight_release_t_s, \
                core.drop_weight.reason
    if not out.reason:
        out.reason = core.drop_weight.reason
    return out
