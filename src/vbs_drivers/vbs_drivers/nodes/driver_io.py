"""The driver node's outputs and its calibrate service: DriverCore's results as messages (a
mixin of vbs_drivers.nodes.driver_node.DriverNode, which owns the lifecycle and inputs)."""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Float64
from vbs_sim.calibration import CalibrationError
from vbs_sim.nodes.common import diagnostic_status, ns_to_stamp, s_to_stamp

from vbs_drivers.driver_core import StampedCommand, TelemetryOutput
from vbs_drivers.telemetry import RawTelemetry
from vbs_interfaces.msg import ActuatorState, PumpCommand, TankState, UnoTelemetry, ValveCommand
from vbs_interfaces.srv import Calibrate
from vbs_sim import topics

QOS_DEPTH = 10
HARDWARE_ID = "vbs_uno"


class DriverIO:
    """Needs ``self.core``, ``self.backend``, ``self.params``, ``self._managed``."""

    _calibration_done: Future | None = None

    def create_outputs(self) -> None:
        pub = self.create_publisher
        self.pump_pub = pub(PumpCommand, topics.PUMP_COMMAND, QOS_DEPTH)
        self.valve_pub = pub(ValveCommand, topics.VALVE_COMMAND, QOS_DEPTH)
        self.pressure_pub = pub(FluidPressure, topics.PRESSURE, QOS_DEPTH)
        self.depth_pub = pub(PoseWithCovarianceStamped, topics.DEPTH, QOS_DEPTH)
        self.tank_pub = pub(TankState, topics.TANK, QOS_DEPTH)
        self.percent_pub = pub(Float64, topics.BALLAST_PERCENT, QOS_DEPTH)
        self.actuator_pub = pub(ActuatorState, topics.ACTUATOR_STATE, QOS_DEPTH)
        self.diag_pub = pub(DiagnosticArray, topics.DIAGNOSTICS, QOS_DEPTH)
        self._managed.extend([self.pump_pub, self.valve_pub, self.pressure_pub,
                               self.depth_pub, self.tank_pub, self.percent_pub,
                               self.actuator_pub, self.diag_pub])
        self.frame_id = self.params["frame_id"]
        self.pose_unknown_variance = self.params["pose_unknown_variance"]

    # -- commands --------------------------------------------------------------------------
    def _send(self, sc: StampedCommand) -> None:
        """pump/command + valves/command for the command; a pulse rides on the message of
        its actuator (pulse_ms), the other message idle (the continuous command is idle
        while a step's pulse starts)."""
        if self.backend is None:
            return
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
        valves.release_drop_weight = bool(cmd.release_drop_weight)
        if pulse is not None and pulse.voltage_v > 0.0:      # pump pulse (U)
            pump.direction, pump.voltage_v = int(pulse.direction), float(pulse.voltage_v)
            pump.pulse_ms = int(pulse.duration_ms)
        elif pulse is not None:                              # valve pulse (O)
            valves.fill_valve_open = pulse.direction > 0
            valves.drain_valve_open = pulse.direction < 0
            valves.pulse_ms = int(pulse.duration_ms)
        self.backend.send(cmd, pulse)
        # valves first: a subscriber applying them in arrival order never sees the pump on
        # against a closed path
        self.valve_pub.publish(valves)
        self.pump_pub.publish(pump)

    # -- estimates -------------------------------------------------------------------------
    def _publish_estimates(self, out: TelemetryOutput) -> None:
        stamp = ns_to_stamp(out.stamp_ns)
        p, t = out.pressure, out.tank
        if out.pressure_valid:     # a reading the transducer cannot give is not passed on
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
        self.percent_pub.publish(Float64(data=float(out.ballast_percent)))
        a = out.actuators
        act = ActuatorState()
        act.header.stamp = stamp
        act.pump_direction = int(a.command.pump_direction)
        act.pump_voltage_v = float(a.command.pump_voltage_v)
        act.pump_power_w, act.pump_energy_j = float(a.pump_power_w), float(a.pump_energy_j)
        act.fill_valve_open = bool(a.command.fill_valve_open)
        act.drain_valve_open = bool(a.command.drain_valve_open)
        act.failsafe_active = bool(a.failsafe_active)
        act.failsafe_reason = a.failsafe_reason
        act.limited_by = a.limited_by
        act.rejected_commands = int(a.rejected_commands)
        act.uno_autonomy_state = int(a.uno_autonomy_state)
        act.uno_guard_level = int(a.uno_guard_level)
        act.pulse_active = bool(a.pulse_active)
        act.last_step_id = int(a.last_step_id)
        act.last_step_mass_kg = float(a.last_step_mass_kg)
        act.pulses_started = int(a.pulses_started)
        act.pulse_mass_kg = float(a.pulse_mass_kg)
        if math.isfinite(a.pulse_flow_start_s):
            act.pulse_flow_start = s_to_stamp(a.pulse_flow_start_s)
        act.pulse_flow_duration_s = float(a.pulse_flow_s)
        act.command_source = a.command_source
        act.no_return_margin_m = float(a.no_return_margin_m)
        act.drop_weight_released = bool(a.drop_weight_released)
        act.drop_weight_reason = a.drop_weight_reason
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
        m.drop_weight_state = int(f.drop_weight_state)
        return m

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        if self.core is None or self.backend is None:
            return
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(stamp_ns)
        arr.status = [diagnostic_status(s.name, s.level, s.message, s.values, HARDWARE_ID)
                      for s in self.core.diagnostics(self.backend.health())]
        self.diag_pub.publish(arr)

    # -- calibrate -------------------------------------------------------------------------
    async def _on_calibrate(self, request: Calibrate.Request, response: Calibrate.Response):
        """Async, so the single-threaded executor keeps delivering the telemetry that the
        procedure steps on while this waits (sim backend: telemetry comes as callbacks)."""
        core = self.core
        response.calibration_file = self.calibration_path
        try:
            proc = core.start_calibration(int(request.kind), float(request.known_volume_l),
                                          float(request.duration_s))
        except CalibrationError as exc:
            response.success, response.message = False, str(exc)
            return response
        self.get_logger().info(f"calibration {type(proc).__name__} started "
                               f"({proc.expected_duration_s:.1f} s of telemetry time)")
        self._calibration_done = Future()
        if core.procedure_done.is_set():   # finished before the future existed
            self._signal_calibration_done()
        timeout = self.create_timer(
            proc.expected_duration_s + self.params["calibration.timeout_margin_s"],
            self._signal_calibration_done, clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            await self._calibration_done
        finally:
            timeout.cancel()
            self.destroy_timer(timeout)
        try:
            result = core.finish_calibration(self.calibration_path)
        except (CalibrationError, OSError) as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.message = result.success, result.message
        response.values = [float(v) for v in result.values]
        self.get_logger().info(f"calibration: {result.message}")
        return response

    def _signal_calibration_done(self) -> None:
        done = self._calibration_done
        if done is not None and not done.done():
            done.set_result(True)
