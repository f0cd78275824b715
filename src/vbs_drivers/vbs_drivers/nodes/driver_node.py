"""ROS 2 driver node of the VBS: a managed (lifecycle) node, a thin adapter around
vbs_drivers.driver_core.DriverCore.

Run alone (parameters: vbs_drivers.nodes.driver_params, defaults included):
    .venv/bin/python -m vbs_drivers.nodes.driver_node --ros-args -p backend:=sim
With ``autostart`` (default) it configures and activates itself; with ``autostart:=false``
a lifecycle manager drives it (lifecycle_msgs ChangeState on ``<node>/change_state``):
  unconfigured --configure--> inactive: the backend is open (serial: banner and firmware
      version checked), every telemetry frame is converted and answered with a hold (pump
      off, valves closed): lockstep frames are answered and the Uno's watchdog is fed, so
      nothing drains by itself at the surface; ballast commands are judged, not obeyed
  inactive --activate--> active: armed (serial: refused when the firmware's guard CRC
      differs from the profile's); ballast commands obeyed, failsafes act
  active --deactivate--> inactive: holds safe (pump off, valves closed), frames answered
  inactive --cleanup--> unconfigured: backend closed, topics and services gone
  any --shutdown--> finalized: backend closed, the process exits
Interface (names in vbs_sim.topics; relative names, launched under a namespace), from
configure on:
  sub  ballast/command              vbs_interfaces/BallastCommand
  sub  ballast/percent_command      std_msgs/Float64  0-100 %, 50 = neutral (actuator level)
  sub  ballast/water_mass_setpoint  std_msgs/Float64  [kg] tank water wanted
  sub  uno/telemetry    vbs_interfaces/UnoTelemetry        (backend sim)
  pub  uno/telemetry    vbs_interfaces/UnoTelemetry        (backend serial: frames received)
  pub  pump/command     vbs_interfaces/PumpCommand
  pub  valves/command   vbs_interfaces/ValveCommand
  pub  pressure         sensor_msgs/FluidPressure           absolute Pa + variance
  pub  depth            geometry_msgs/PoseWithCovarianceStamped  ENU, z = -depth
  pub  tank             vbs_interfaces/TankState            from the flow sensor
  pub  ballast/percent  std_msgs/Float64                    the tank's water on that scale
  pub  actuators/state  vbs_interfaces/ActuatorState        applied command, failsafe, steps
  pub  /diagnostics     diagnostic_msgs/DiagnosticArray
  srv  calibrate        vbs_interfaces/Calibrate
  srv  clear_failsafe   std_srvs/Trigger                    release latched failsafes
  srv  release_drop_weight std_srvs/Trigger                 drop the weight (irreversible)
"""
from __future__ import annotations

import sys
import time

import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from vbs_sim.calibration import load_calibration, resolve_calibration_path
from vbs_sim.nodes.common import declare_parameters, run_node, stamp_to_ns
from vbs_sim.profile import load_profile
from vbs_sim.uno_guard import guard_config
from vbs_uno.protocol import FIRMWARE_VERSION

from vbs_drivers.allocator import BallastRequest
from vbs_drivers.backends.serial_backend import SerialBackend, SerialConfig
from vbs_drivers.backends.sim_backend import SimBackend
from vbs_drivers.driver_core import DriverCore, limits_overrides
from vbs_drivers.limits import DriverLimits
from vbs_drivers.nodes import driver_params
from vbs_drivers.nodes.driver_io import DriverIO
from vbs_drivers.telemetry import RawTelemetry
from vbs_interfaces.msg import BallastCommand, UnoTelemetry
from vbs_interfaces.srv import Calibrate
from vbs_sim import topics

QOS_DEPTH = 10   # reliable, keep last 10 (lockstep needs every command delivered)
WALL_TICK_S = 0.1
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class StartupError(RuntimeError):
    """autostart could not configure or activate the driver (one line, exit 2)."""


class DriverNode(DriverIO, LifecycleNode):
    NODE_NAME = "driver"

    def __init__(self) -> None:
        LifecycleNode.__init__(self, self.NODE_NAME)
        self.params = declare_parameters(self, driver_params.PARAMETERS, driver_params.CHECKS)
        self.profile = load_profile(self.params["profile"])
        self.calibration_path = str(resolve_calibration_path(self.params["calibration_file"]))
        load_calibration(self.calibration_path)        # a broken file: refused at start
        self.expected_guard = guard_config(self.profile)   # what the firmware must be built with
        DriverLimits.from_profile(self.profile, limits_overrides(self.params))   # checked now
        self.core: DriverCore | None = None
        self.backend = None
        self._managed: list = []
        self.command_topics = {t: self.resolve_topic_name(t) for t in (
            topics.BALLAST_COMMAND, topics.BALLAST_PERCENT_COMMAND,
            topics.BALLAST_WATER_SETPOINT)}
        if self.params["autostart"]:
            for name, trigger in (("configure", self.trigger_configure),
                                  ("activate", self.trigger_activate)):
                if trigger() != SUCCESS:
                    raise StartupError(f"autostart: {name} failed: {self._last_failure}")
        state = "active" if self.params["autostart"] else \
            "unconfigured, waiting for a lifecycle manager (configure, activate)"
        self.get_logger().info(
            f"driver ready: backend {self.params['backend']}, profile {self.profile.name}, "
            f"{state}")

    _last_failure = ""

    def _fail(self, reason: str) -> TransitionCallbackReturn:
        self._last_failure = reason
        self.get_logger().error(reason)
        return FAILURE

    # -- lifecycle ---------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.params
        try:
            self.core = DriverCore(self.profile, p, load_calibration(self.calibration_path))
        except ValueError as exc:      # a calibration file changed since the start, ...
            return self._fail(f"configure: {exc}")
        self.core.disarm()
        self.create_outputs()
        add = self._managed.append
        add(self.create_subscription(BallastCommand, topics.BALLAST_COMMAND, self._on_ballast,
                                     QOS_DEPTH))
        add(self.create_subscription(Float64, topics.BALLAST_PERCENT_COMMAND, self._on_percent,
                                     QOS_DEPTH))
        add(self.create_subscription(Float64, topics.BALLAST_WATER_SETPOINT,
                                     self._on_water_setpoint, QOS_DEPTH))
        if p["backend"] == "sim":
            self.backend = SimBackend(p["link_timeout_s"])
            self.telemetry_pub = None
            add(self.create_subscription(UnoTelemetry, topics.UNO_TELEMETRY, self._on_uno_msg,
                                         QOS_DEPTH))
        else:
            self.backend = SerialBackend(SerialConfig.from_params(p, self.expected_guard),
                                         clock_ns=lambda: self.get_clock().now().nanoseconds)
            self.telemetry_pub = self.create_publisher(UnoTelemetry, topics.UNO_TELEMETRY,
                                                       QOS_DEPTH)
            add(self.telemetry_pub)
        add(self.create_service(Calibrate, topics.CALIBRATE, self._on_calibrate,
                                callback_group=MutuallyExclusiveCallbackGroup()))
        add(self.create_service(Trigger, topics.CLEAR_FAILSAFE, self._on_clear_failsafe))
        add(self.create_service(Trigger, topics.RELEASE_DROP_WEIGHT,
                                self._on_release_drop_weight))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # link-down reporting and the stale-depth failsafe must not depend on telemetry
        add(self.create_timer(p["diagnostics_period_s"], self._on_diag_timer, clock=steady))
        add(self.create_timer(WALL_TICK_S, self._on_wall_tick, clock=steady))
        self.backend.start(self._on_frame)
        if p["backend"] == "serial":
            reason = self._wait_for_firmware()
            if reason:
                self._teardown()
                return self._fail(f"configure: {reason}")
        self.get_logger().info(
            f"configured: backend {p['backend']}, calibration {self.core.calibration.path} "
            f"({'loaded' if self.core.calibration.loaded else 'absent'}); holding until "
            "activated")
        return SUCCESS

    def _wait_for_firmware(self) -> str:
        """'' once the serial link streams a firmware of this tree, else why not."""
        c = self.params
        deadline = time.monotonic() + c["serial.banner_timeout_s"] + 5.0
        health = self.backend.health()
        while time.monotonic() < deadline and health.state != "streaming":
            time.sleep(0.05)
            health = self.backend.health()
        if health.state != "streaming":
            return (f"no firmware streaming on {c['port']} ({health.state}"
                    f"{': ' + health.last_error if health.last_error else ''})")
        fw = health.firmware_version
        if fw.startswith("unknown"):
            self.get_logger().warning(f"firmware version {fw}: accepted (it answers the "
                                      "protocol)")
        elif fw != FIRMWARE_VERSION:
            return f"firmware {fw} on {c['port']}, this driver needs {FIRMWARE_VERSION}"
        return ""

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.backend is not None and self.backend.health().guard_crc_match is False:
            return self._fail("activate refused: the firmware's guard configuration CRC "
                              "differs from the profile's (firmware built for another "
                              "vehicle; /diagnostics 'vbs_driver: link')")
        self.core.arm()
        self._log_events()
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.core.disarm()
        self._log_events()
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        # finalized: nothing left to do; end the process once the transition is answered
        self._exit_timer = self.create_timer(0.2, self._exit,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return SUCCESS

    def _exit(self) -> None:
        self._exit_timer.cancel()
        rclpy.try_shutdown(context=self.context)

    def _teardown(self) -> None:
        if self.backend is not None:
            self.backend.close()
            self.backend = None
        for e in self._managed:
            kind = type(e).__name__
            destroy = {"Subscription": self.destroy_subscription,
                       "Publisher": self.destroy_publisher, "Service": self.destroy_service,
                       "Timer": self.destroy_timer}.get(kind)
            if destroy is not None:
                destroy(e)
        self._managed.clear()
        self.core = None

    # -- inputs ----------------------------------------------------------------------------
    def _command_publishers(self, topic: str) -> list[str]:
        """Fully qualified names of the nodes publishing a command topic (the ROS graph)."""
        infos = self.get_publishers_info_by_topic(self.command_topics[topic])
        return [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]

    def _on_ballast(self, msg: BallastCommand) -> None:
        request = BallastRequest(int(msg.mode), float(msg.rate_kg_s),
                                 float(msg.target_water_mass_kg), float(msg.mass_step_kg),
                                 int(msg.step_id))
        sc = self.core.on_ballast(request, stamp_to_ns(msg.header.stamp), msg.source,
                                  self._command_publishers(topics.BALLAST_COMMAND))
        self._answer(sc)

    def _on_percent(self, msg: Float64) -> None:
        self._answer(self.core.on_percent(
            float(msg.data), self._command_publishers(topics.BALLAST_PERCENT_COMMAND)))

    def _on_water_setpoint(self, msg: Float64) -> None:
        self._answer(self.core.on_water_setpoint(
            float(msg.data), self._command_publishers(topics.BALLAST_WATER_SETPOINT)))

    def _answer(self, sc) -> None:
        if sc is not None:
            self._send(sc)
        self._log_events()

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
            net_flow_pulses=msg.net_flow_pulses, drop_weight_state=msg.drop_weight_state))

    def _on_frame(self, frame: RawTelemetry) -> None:
        """A telemetry frame from the backend (executor thread or the serial thread)."""
        core = self.core
        if core is None:
            return
        out = core.on_telemetry(frame)
        if core.procedure_done.is_set():
            self._signal_calibration_done()
        if self.telemetry_pub is not None:
            self.telemetry_pub.publish(self._uno_msg(frame, out.stamp_ns))
        self._publish_estimates(out)
        if out.command is not None:
            self._send(out.command)
        if core.diagnostics_due(out.stamp_ns):
            self._publish_diagnostics(out.stamp_ns)
        self._log_events()

    def _on_wall_tick(self) -> None:
        if self.core is None:
            return
        sc = self.core.on_wall_tick()
        if sc is not None:
            self._send(sc)
        self._log_events()

    def _on_diag_timer(self) -> None:
        if self.backend is None:
            return
        if self.core is not None and self.core.authority.owner:
            self.core.check_publishers({t: self._command_publishers(t) for t in self.command_topics})
        if not self.backend.health().connected:   # no telemetry drives diagnostics
            self._publish_diagnostics(self.get_clock().now().nanoseconds)
        self._log_events()

    def _on_clear_failsafe(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.core.clear_failsafe()
        self._log_events()
        return response

    def _on_release_drop_weight(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.core.release_drop_weight()
        self.get_logger().warning(f"release_drop_weight: {response.message}")
        self._log_events()
        return response

    def _log_events(self) -> None:
        if self.core is None:
            return
        for event in self.core.take_events():
            if event.startswith("failsafe"):
                self.get_logger().error(event)
            else:
                self.get_logger().info(event)

    def destroy_node(self) -> None:
        if getattr(self, "backend", None) is not None:
            self.backend.close()
        super().destroy_node()


def main() -> int:
    # single-threaded: faster than the multi-threaded executor (lockstep)
    return run_node(DriverNode, errors=(StartupError,))


if __name__ == "__main__":
    sys.exit(main())
