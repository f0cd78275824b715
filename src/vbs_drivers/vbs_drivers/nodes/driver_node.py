"""ROS 2 driver node of the VBS: a thin adapter around vbs_drivers.driver_core.DriverCore.

Run alone (parameters: vbs_drivers.nodes.driver_params, defaults included):
    .venv/bin/python -m vbs_drivers.nodes.driver_node --ros-args -p backend:=sim
Interface (names in vbs_sim.topics; relative names, launched under a namespace):
  sub  ballast/command  vbs_interfaces/BallastCommand
  sub  uno/telemetry    vbs_interfaces/UnoTelemetry        (backend sim)
  pub  uno/telemetry    vbs_interfaces/UnoTelemetry        (backend serial: frames received)
  pub  pump/command     vbs_interfaces/PumpCommand
  pub  valves/command   vbs_interfaces/ValveCommand
  pub  pressure         sensor_msgs/FluidPressure           absolute Pa + variance
  pub  depth            geometry_msgs/PoseWithCovarianceStamped  ENU, z = -depth
  pub  tank             vbs_interfaces/TankState            from the flow sensor
  pub  actuators/state  vbs_interfaces/ActuatorState        applied command, pump power/energy
  pub  /diagnostics     diagnostic_msgs/DiagnosticArray
  srv  calibrate        vbs_interfaces/Calibrate
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import FluidPressure
from vbs_sim.calibration import CalibrationError, load_calibration, resolve_calibration_path
from vbs_sim.nodes.common import (
    declare_parameters,
    diagnostic_status,
    ns_to_stamp,
    run_node,
    stamp_to_ns,
)
from vbs_sim.profile import load_profile

from vbs_drivers.allocator import BallastRequest
from vbs_drivers.backends.serial_backend import SerialBackend, SerialConfig
from vbs_drivers.backends.sim_backend import SimBackend
from vbs_drivers.driver_core import DriverCore, StampedCommand, TelemetryOutput
from vbs_drivers.nodes import driver_params
from vbs_drivers.telemetry import RawTelemetry
from vbs_interfaces.msg import (
    ActuatorState,
    BallastCommand,
    PumpCommand,
    TankState,
    UnoTelemetry,
    ValveCommand,
)
from vbs_interfaces.srv import Calibrate
from vbs_sim import topics

QOS_DEPTH = 10   # reliable, keep last 10 (lockstep needs every command delivered)
HARDWARE_ID = "vbs_uno"


class DriverNode(Node):
    NODE_NAME = "driver"

    def __init__(self) -> None:
        super().__init__(self.NODE_NAME)
        params = declare_parameters(self, driver_params.PARAMETERS, driver_params.CHECKS)
        profile = load_profile(params["profile"])
        self.calibration_path = str(resolve_calibration_path(params["calibration_file"]))
        self.core = DriverCore(profile, params, load_calibration(self.calibration_path))
        self.frame_id = params["frame_id"]
        self.pose_unknown_variance = params["pose_unknown_variance"]
        self.timeout_margin_s = params["calibration.timeout_margin_s"]
        self._calibration_done: Future | None = None

        self.pump_pub = self.create_publisher(PumpCommand, topics.PUMP_COMMAND, QOS_DEPTH)
        self.valve_pub = self.create_publisher(ValveCommand, topics.VALVE_COMMAND, QOS_DEPTH)
        self.pressure_pub = self.create_publisher(FluidPressure, topics.PRESSURE, QOS_DEPTH)
        self.depth_pub = self.create_publisher(PoseWithCovarianceStamped, topics.DEPTH,
                                               QOS_DEPTH)
        self.tank_pub = self.create_publisher(TankState, topics.TANK, QOS_DEPTH)
        self.actuator_pub = self.create_publisher(ActuatorState, topics.ACTUATOR_STATE,
                                                  QOS_DEPTH)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, QOS_DEPTH)
        self.create_subscription(BallastCommand, topics.BALLAST_COMMAND, self._on_ballast,
                                 QOS_DEPTH)
        if params["backend"] == "sim":
            self.backend = SimBackend(params["link_timeout_s"])
            self.telemetry_pub = None
            self.create_subscription(UnoTelemetry, topics.UNO_TELEMETRY, self._on_uno_msg,
                                     QOS_DEPTH)
        else:
            self.backend = SerialBackend(SerialConfig.from_params(params),
                                         clock_ns=lambda: self.get_clock().now().nanoseconds)
            self.telemetry_pub = self.create_publisher(UnoTelemetry, topics.UNO_TELEMETRY,
                                                       QOS_DEPTH)
        self.create_service(Calibrate, topics.CALIBRATE, self._on_calibrate,
                            callback_group=MutuallyExclusiveCallbackGroup())
        # link-down reporting must not depend on telemetry (or on /clock): steady time
        self.create_timer(params["diagnostics_period_s"], self._on_diag_timer,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.backend.start(self._on_frame)
        self.get_logger().info(
            f"driver ready: backend {params['backend']}, profile {profile.name}, calibration "
            f"{self.core.calibration.path} ({'loaded' if self.core.calibration.loaded else 'absent'})")

    # -- inputs ----------------------------------------------------------------------------
    def _on_ballast(self, msg: BallastCommand) -> None:
        request = BallastRequest(int(msg.mode), float(msg.rate_kg_s),
                                 float(msg.target_water_mass_kg), float(msg.mass_step_kg),
                                 int(msg.step_id))
        self._send(self.core.on_ballast(request, stamp_to_ns(msg.header.stamp)))

    def _on_uno_msg(self, msg: UnoTelemetry) -> None:
        self.backend.feed(RawTelemetry(
            stamp_s=stamp_to_ns(msg.header.stamp) * 1e-9, seq=msg.seq,
            uno_time_ms=msg.uno_time_ms, pressure_adc=msg.pressure_adc,
            pressure_adc_samples=msg.pressure_adc_samples, flow_pulses=msg.flow_pulses,
            pump_pwm=msg.pump_pwm, pump_direction=msg.pump_direction,
            fill_valve_open=msg.fill_valve_open, drain_valve_open=msg.drain_valve_open,
            failsafe_active=msg.failsafe_active, rejected_commands=msg.rejected_commands,
            stamp_ns=stamp_to_ns(msg.header.stamp), autonomy_state=msg.autonomy_state,
            guard_level=msg.guard_level, pulse_state=msg.pulse_state,
            net_flow_pulses=msg.net_flow_pulses))

    def _on_frame(self, frame: RawTelemetry) -> None:
        """A telemetry frame from the backend (executor thread or the serial thread)."""
        out = self.core.on_telemetry(frame)
        if self.core.procedure_done.is_set():
            self._signal_calibration_done()
        if self.telemetry_pub is not None:
            self.telemetry_pub.publish(self._uno_msg(frame, out.stamp_ns))
        self._publish_estimates(out)
        if out.command is not None:
            self._send(out.command)
        if self.core.diagnostics_due(out.stamp_ns):
            self._publish_diagnostics(out.stamp_ns)

    def _on_diag_timer(self) -> None:
        health = self.backend.health()
        if not health.connected:   # no telemetry drives diagnostics: report from here
            self._publish_diagnostics(self.get_clock().now().nanoseconds)

    async def _on_calibrate(self, request: Calibrate.Request, response: Calibrate.Response):
        """Async, so the single-threaded executor keeps delivering the telemetry that the
        procedure steps on while this waits (sim backend: telemetry comes as callbacks)."""
        response.calibration_file = self.calibration_path
        try:
            proc = self.core.start_calibration(int(request.kind), float(request.known_volume_l),
                                               float(request.duration_s))
        except CalibrationError as exc:
            response.success, response.message = False, str(exc)
            return response
        self.get_logger().info(f"calibration {type(proc).__name__} started "
                               f"({proc.expected_duration_s:.1f} s of telemetry time)")
        self._calibration_done = Future()
        if self.core.procedure_done.is_set():   # finished before the future existed
            self._signal_calibration_done()
        timeout = self.create_timer(proc.expected_duration_s + self.timeout_margin_s,
                                    self._on_calibration_timeout,
                                    clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            await self._calibration_done
        finally:
            timeout.cancel()
            self.destroy_timer(timeout)
        try:
            result = self.core.finish_calibration(self.calibration_path)
        except (CalibrationError, OSError) as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.message = result.success, result.message
        response.values = [float(v) for v in result.values]
        self.get_logger().info(f"calibration: {result.message}")
        return response

    def _on_calibration_timeout(self) -> None:
        self._signal_calibration_done()

    def _signal_calibration_done(self) -> None:
        done = self._calibration_done
        if done is not None and not done.done():
            done.set_result(True)

    # -- outputs ---------------------------------------------------------------------------
    def _send(self, sc: StampedCommand) -> None:
        """pump/command + valves/command for the command; a pulse rides on the message of
        its actuator (pulse_ms), the other message idle (the continuous command is idle
        while a step's pulse starts)."""
        stamp = ns_to_stamp(sc.stamp_ns)
        cmd, pulse = sc.command, sc.pulse
        pump = PumpCommand()
        pump.header.stamp = stamp
        pump.direction = int(cmd.pump_direction)
        pump.voltage_v = float(cmd.pump_voltage_v)
        valves = ValveCommand()
        valves.header.stamp = stamp
        valves.fill_valve_open = bool(cmd.fill_valve_open)
        valves.drain_valve_open = bool(cmd.drain_valve_open)
        if pulse is not None and pulse.voltage_v > 0.0:      # pump pulse (U)
            pump.direction, pump.voltage_v = int(pulse.direction), float(pulse.voltage_v)
            pump.pulse_ms = int(pulse.duration_ms)
        elif pulse is not None:                              # valve pulse (O)
            valves.fill_valve_open = pulse.direction > 0
            valves.drain_valve_open = pulse.direction < 0
            valves.pulse_ms = int(pulse.duration_ms)
        if pulse is None:
            self.backend.send(cmd)
        else:
            self.backend.send(cmd, pulse)
        # valves first: a subscriber applying them in arrival order never sees the pump on
        # against a closed path
        self.valve_pub.publish(valves)
        self.pump_pub.publish(pump)

    def _publish_estimates(self, out: TelemetryOutput) -> None:
        stamp = ns_to_stamp(out.stamp_ns)
        p, t = out.pressure, out.tank
        fp = FluidPressure()
        fp.header.stamp, fp.header.frame_id = stamp, self.frame_id
        fp.fluid_pressure, fp.variance = float(p.absolute_pa), float(p.variance_pa2)
        self.pressure_pub.publish(fp)
        pose = PoseWithCovarianceStamped()
        pose.header.stamp, pose.header.frame_id = stamp, self.frame_id
        pose.pose.pose.position.z = -float(p.depth_m)     # REP-103 ENU: z up
        pose.pose.pose.orientation.w = 1.0
        cov = [0.0] * 36
        for i in range(6):
            cov[i * 7] = self.pose_unknown_variance
        cov[14] = float(p.depth_variance_m2)              # (z, z)
        pose.pose.covariance = cov
        self.depth_pub.publish(pose)
        tank = TankState()
        tank.header.stamp = stamp
        tank.water_mass_kg = float(t.water_mass_kg)
        tank.water_volume_m3 = float(t.water_volume_m3)
        tank.fill_fraction = float(t.fill_fraction)
        tank.inner_volume_m3 = float(t.inner_volume_m3)
        tank.air_pressure_pa = float(t.air_pressure_pa)
        tank.water_mass_variance_kg2 = float(t.water_mass_variance_kg2)
        tank.relief_valve_open = bool(t.relief_valve_open)
        tank.at_empty_limit = bool(t.at_empty_limit)
        tank.at_full_limit = bool(t.at_full_limit)
        self.tank_pub.publish(tank)
        a = out.actuators
        act = ActuatorState()
        act.header.stamp = stamp
        act.pump_direction = int(a.command.pump_direction)
        act.pump_voltage_v = float(a.command.pump_voltage_v)
        act.pump_power_w, act.pump_energy_j = float(a.pump_power_w), float(a.pump_energy_j)
        act.fill_valve_open = bool(a.command.fill_valve_open)
        act.drain_valve_open = bool(a.command.drain_valve_open)
        act.failsafe_active = bool(a.failsafe_active)
        act.limited_by = a.limited_by
        act.rejected_commands = int(a.rejected_commands)
        act.pulse_active = bool(a.pulse_active)
        act.last_step_id = int(a.last_step_id)
        act.last_step_mass_kg = float(a.last_step_mass_kg)
        self.actuator_pub.publish(act)

    def _uno_msg(self, f: RawTelemetry, stamp_ns: int) -> UnoTelemetry:
        m = UnoTelemetry()
        m.header.stamp = ns_to_stamp(stamp_ns)
        m.seq, m.uno_time_ms = int(f.seq), int(f.uno_time_ms)
        m.pressure_adc, m.pressure_adc_samples = float(f.pressure_adc), int(f.pressure_adc_samples)
        m.flow_pulses, m.pump_pwm = int(f.flow_pulses), int(f.pump_pwm)
        m.pump_direction = int(f.pump_direction)
        m.fill_valve_open, m.drain_valve_open = bool(f.fill_valve_open), bool(f.drain_valve_open)
        m.failsafe_active, m.rejected_commands = bool(f.failsafe_active), int(f.rejected_commands)
        m.autonomy_state, m.guard_level = int(f.autonomy_state), int(f.guard_level)
        m.pulse_state, m.net_flow_pulses = int(f.pulse_state), int(f.net_flow_pulses)
        return m

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(stamp_ns)
        arr.status = [diagnostic_status(s.name, s.level, s.message, s.values, HARDWARE_ID)
                      for s in self.core.diagnostics(self.backend.health())]
        self.diag_pub.publish(arr)

    def destroy_node(self) -> None:
        backend = getattr(self, "backend", None)
        if backend is not None:
            backend.close()
        super().destroy_node()


def main() -> int:
    # single-threaded: faster than the multi-threaded executor (lockstep)
    return run_node(DriverNode)


if __name__ == "__main__":
    sys.exit(main())
