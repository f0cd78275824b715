"""Depth controller node: a thin adapter over vbs_control.depth_loop.DepthLoop (estimator,
modes, goals, safety, energy; the same object the bench runs). A GoToDepth action, a plain
setpoint topic, the mode / emergency-surface services, GoalEvents on ``controller/goals``.

Every ballast command carries the stamp of the depth sample it answers (the lockstep rule
of docs/contracts.md) and this node's name as ``source`` (the driver obeys one source).
Goals, preemption, cancel and idle behave as DepthLoop's docstring says; in short: a goal
may come at any time, a newer goal or a depth_setpoint preempts it (aborted, "preempted"),
cancel brakes and holds where the vehicle comes to rest, the deepest target is the rated
depth less ``rated_margin_m`` (said in the result message). A respawned controller resumes
from ``state_file`` (vbs_control.loop_state)."""
from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64, Header
from std_srvs.srv import Trigger
from vbs_sim.nodes.common import (
    declare_parameters,
    diagnostic_status,
    run_node,
    s_to_stamp,
    stamp_to_s,
)
from vbs_sim.profile import load_profile

from vbs_control import goal_events as ge
from vbs_control.depth_loop import MODE_EMERGENCY, MODE_NAMES, PHASE_IDLE, DepthLoop
from vbs_control.nodes import depth_controller_params as spec
from vbs_control.step_ramp import PulseReport
from vbs_interfaces.action import GoToDepth
from vbs_interfaces.msg import (
    ActuatorState,
    BallastCommand,
    ControllerStatus,
    GoalEvent,
    TankState,
)
from vbs_interfaces.srv import SetMode
from vbs_sim import topics

FEEDBACK_PERIOD_S = 0.5   # [s, sim or wall] between action feedback messages


def _stamp(t_s: float):
    return s_to_stamp(t_s) if math.isfinite(t_s) else s_to_stamp(0.0)


class DepthControllerNode(Node):
    NODE_NAME = "depth_controller"

    def __init__(self):
        super().__init__(self.NODE_NAME)
        # every tuning parameter (units, ranges: depth_controller_params), e.g.
        # -p reference.rate_fraction:=0.8; the gains follow from the model
        self.cfg = p = declare_parameters(self, spec.PARAMETERS, spec.CHECKS)
        self.profile = load_profile(p["profile"])
        self.loop = DepthLoop.from_parameters(self.profile, p)
        self.source = self.get_fully_qualified_name()
        self.futures: dict[str, Future] = {}
        self.handles: dict[str, object] = {}
        self._last_feedback_s = -math.inf
        self._last_diag_s = -math.inf

        self.ballast_pub = self.create_publisher(BallastCommand, topics.BALLAST_COMMAND, 10)
        self.status_pub = self.create_publisher(ControllerStatus, topics.CONTROLLER_STATUS, 10)
        self.goal_pub = self.create_publisher(GoalEvent, topics.CONTROLLER_GOALS, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(PoseWithCovarianceStamped, topics.DEPTH, self.on_depth, 10)
        self.create_subscription(TankState, topics.TANK, self.on_tank, 10)
        self.create_subscription(ActuatorState, topics.ACTUATOR_STATE, self.on_actuators, 10)
        self.create_subscription(Float64, topics.DEPTH_SETPOINT, self.on_setpoint, 10)
        self.create_service(SetMode, topics.SET_MODE, self.on_set_mode)
        self.create_service(Trigger, topics.EMERGENCY_SURFACE, self.on_emergency)
        self.action = ActionServer(
            self, GoToDepth, topics.GO_TO_DEPTH, execute_callback=self.execute_goal,
            goal_callback=self.on_goal_request, cancel_callback=self.on_cancel)
        self.get_logger().info(
            f"depth controller ready: strategy {self.loop.strategy}, rated depth "
            f"{self.loop.rated_depth_m:.0f} m, deepest hold "
            f"{self.loop.controller.setpoint_limits_m()[1]:.2f} m, energy mode "
            f"{p['energy_mode']}" + (f", state file {p['state_file']}" if p["state_file"]
                                     else ""))

    # --- sensor path: one control step per depth sample -----------------------------------
    def on_depth(self, msg: PoseWithCovarianceStamped):
        t_s = stamp_to_s(msg.header.stamp)
        command = self.loop.on_depth(t_s, -msg.pose.pose.position.z,   # REP-103: z = -depth
                                     msg.pose.covariance[14])
        self.ballast_pub.publish(BallastCommand(
            header=msg.header, mode=command.mode, rate_kg_s=float(command.rate_kg_s),
            mass_step_kg=float(command.mass_step_kg), step_id=int(command.step_id),
            source=self.source))
        self.status_pub.publish(self._status(msg.header))
        self._dispatch()
        self._feedback(t_s)
        if t_s - self._last_diag_s >= self.cfg["diagnostics_period_s"]:
            self._last_diag_s = t_s
            self._publish_diagnostics(msg.header)

    def on_tank(self, msg: TankState):
        self.loop.on_tank(msg.water_mass_kg, msg.water_mass_variance_kg2,
                          stamp_to_s(msg.header.stamp))

    def on_actuators(self, msg: ActuatorState):
        start = msg.pulse_flow_start
        self.loop.on_actuators(msg.pump_energy_j, (msg.pump_voltage_v, msg.pump_direction,
                                                   msg.fill_valve_open, msg.drain_valve_open),
                               msg.last_step_id, PulseReport(
                                   msg.pulses_started, msg.pulse_mass_kg,
                                   stamp_to_s(start) if start.sec or start.nanosec else math.nan,
                                   msg.pulse_flow_duration_s), stamp_to_s(msg.header.stamp))

    def on_setpoint(self, msg: Float64):
        reason = self.loop.set_setpoint(float(msg.data))
        if reason:
            self.get_logger().warning(reason)
        self._dispatch()

    # --- services -------------------------------------------------------------------------
    def on_set_mode(self, request, response):
        reason = self.loop.set_mode(request.mode)
        response.success = not reason
        response.message = reason or f"mode {MODE_NAMES[request.mode]}"
        self.get_logger().info(response.message)
        self._dispatch()
        return response

    def on_emergency(self, _request, response):
        self.loop.set_mode(MODE_EMERGENCY)
        self.get_logger().warning("EMERGENCY SURFACE: draining ballast (latched until idle)")
        response.success, response.message = True, "emergency surface engaged"
        self._dispatch()
        return response

    # --- GoToDepth action -----------------------------------------------------------------
    @staticmethod
    def _spec(goal) -> ge.GoalSpec:
        return ge.GoalSpec(goal.target_depth_m, goal.hold_time_s, goal.tolerance_m,
                           goal.timeout_s, goal.energy_mode)

    def on_goal_request(self, goal):
        reason = self.loop.check_goal(self._spec(goal))
        if reason:
            self.get_logger().warning(reason)
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def on_cancel(self, goal_handle):
        self.loop.cancel_goal(bytes(goal_handle.goal_id.uuid).hex())
        self._dispatch()
        return CancelResponse.ACCEPT

    async def execute_goal(self, goal_handle):
        """A task of the single-threaded executor: it waits on a future that _dispatch
        completes when the loop reports the goal's end, so no thread blocks meanwhile."""
        goal_id = bytes(goal_handle.goal_id.uuid).hex()
        future = Future()
        self.futures[goal_id], self.handles[goal_id] = future, goal_handle
        reason = self.loop.start_goal(goal_id, self._spec(goal_handle.request))
        if reason:        # the state changed between accept and execute (emergency)
            self.futures.pop(goal_id, None)
            self.handles.pop(goal_id, None)
            goal_handle.abort()
            return GoToDepth.Result(success=False, message=reason)
        self._last_feedback_s = -math.inf
        self._dispatch()
        result: ge.GoalResult = await future
        if result.outcome == ge.EVENT_CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        self.get_logger().info(f"goal {goal_handle.request.target_depth_m:.1f} m: "
                               f"{result.message}")
        return GoToDepth.Result(
            success=result.success, message=result.message, final_depth_m=result.final_depth_m,
            final_error_m=result.final_error_m, arrival_time_s=result.arrival_time_s,
            elapsed_s=result.elapsed_s, overshoot_m=result.overshoot_m,
            pump_energy_j=result.pump_energy_j, start_stamp=_stamp(result.start_t_s),
            arrival_stamp=_stamp(result.arrival_t_s), start_depth_m=result.start_depth_m,
            energy_eq19_j=result.energy_eq19_j, energy_eq20_j=result.energy_eq20_j)

    def _dispatch(self) -> None:
        """Publish the loop's goal events; complete the futures of finished goals."""
        for ev in self.loop.pop_events():
            self.goal_pub.publish(GoalEvent(
                header=self._header(ev.t_s), goal_id=ev.goal_id, event=ev.event,
                target_depth_m=ev.target_depth_m, tolerance_m=ev.tolerance_m,
                hold_time_s=ev.hold_time_s, energy_mode=ev.energy_mode,
                start_stamp=_stamp(ev.start_t_s), arrival_stamp=_stamp(ev.arrival_t_s),
                start_depth_m=ev.start_depth_m, depth_m=ev.depth_m, overshoot_m=ev.overshoot_m,
                pump_energy_j=ev.pump_energy_j, energy_eq19_j=ev.energy_eq19_j,
                energy_eq20_j=ev.energy_eq20_j, message=ev.message))
            if ev.event in ge.TERMINAL_EVENTS:
                future = self.futures.pop(ev.goal_id, None)
                self.handles.pop(ev.goal_id, None)
                result = self.loop.results.get(ev.goal_id)
                if future is not None and result is not None and not future.done():
                    future.set_result(result)

    def _feedback(self, t_s: float) -> None:
        active = self.loop.feedback()
        if active is None or t_s - self._last_feedback_s < FEEDBACK_PERIOD_S:
            return
        goal_id, tracker, _note = active
        handle = self.handles.get(goal_id)
        if handle is None:
            return
        self._last_feedback_s = t_s
        est = self.loop.estimator.state
        handle.publish_feedback(GoToDepth.Feedback(
            current_depth_m=tracker.depth_m, depth_error_m=tracker.error_m,
            heave_velocity_mps=est.velocity_mps, elapsed_s=tracker.elapsed_s,
            phase=tracker.phase))

    # --- outputs --------------------------------------------------------------------------
    @staticmethod
    def _header(t_s: float) -> Header:
        return Header(stamp=_stamp(t_s), frame_id="")

    def _status(self, header) -> ControllerStatus:
        lp = self.loop
        est = lp.estimator.state
        no_return, margin = lp.no_return()
        s = ControllerStatus(
            header=header, strategy=lp.strategy, mode=lp.mode, setpoint_depth_m=lp.setpoint_m,
            estimated_depth_m=est.depth_m, estimated_velocity_mps=est.velocity_mps,
            estimated_net_buoyancy_kg=est.net_buoyancy_kg,
            depth_error_m=est.depth_m - lp.setpoint_m,
            commanded_rate_kg_s=float(lp.last_rate_kg_s), phase=lp.phase,
            energy_mode=ge.ENERGY_MODE_ECONOMY if lp.economy else ge.ENERGY_MODE_FAST,
            no_return_depth_m=float(no_return), no_return_margin_m=float(margin))
        out = lp.last_output
        if out is not None:
            s.reference_depth_m = float(out.reference_depth_m)
            s.reference_velocity_mps = float(out.reference_velocity_mps)
            s.saturated = bool(out.saturated)
        return s

    def _publish_diagnostics(self, header):
        lp = self.loop
        level, message = DiagnosticStatus.OK, f"{MODE_NAMES[lp.mode]} ({lp.phase})"
        if lp.mode == MODE_EMERGENCY:
            level, message = DiagnosticStatus.WARN, "emergency surface latched"
        elif lp.leak_warning:
            level, message = DiagnosticStatus.WARN, lp.leak_warning
        est = lp.estimator.state
        no_return, margin = lp.no_return()
        status = diagnostic_status("vbs: depth_controller", level, message, (
            ("strategy", lp.strategy), ("phase", lp.phase if lp.mode else PHASE_IDLE),
            ("energy_mode", "economy" if lp.economy else "fast"),
            ("setpoint_m", f"{lp.setpoint_m:.3f}"),
            ("deepest_setpoint_m", f"{lp.controller.setpoint_limits_m()[1]:.2f}"),
            ("estimated_depth_m", f"{est.depth_m:.3f}"),
            ("estimated_velocity_mps", f"{est.velocity_mps:.4f}"),
            ("estimated_net_buoyancy_kg", f"{est.net_buoyancy_kg:.4f}"),
            ("buoyancy_bias_kg", f"{est.buoyancy_bias_kg:.4f}"),
            ("drag_scale_estimated", f"{est.drag_scale:.3f}"),
            ("drag_scale_sd", f"{est.drag_scale_sd:.3f}"),
            ("drag_scale_planned", f"{lp.controller.drag_scale:.3f}"),
            ("pinned_at_surface", str(est.pinned)),
            ("rejected_depth_samples", str(lp.estimator.rejected_depth_samples)),
            ("no_return_depth_m", f"{no_return:.2f}"), ("no_return_margin_m", f"{margin:.2f}"),
            ("leak_drift_kg", f"{lp.leak.drift_kg:.3f}")), hardware_id="vbs")
        self.diag_pub.publish(DiagnosticArray(header=header, status=[status]))


def main() -> int:
    # single-threaded: ~3x the message rate of the multi-threaded executor
    return run_node(DepthControllerNode)


if __name__ == "__main__":
    sys.exit(main())
