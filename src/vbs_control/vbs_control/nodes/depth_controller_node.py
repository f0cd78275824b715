"""Depth controller node: estimator + controller on every depth sample, a GoToDepth action,
a plain setpoint topic, and the mode / emergency-surface services.

The estimation and control are vbs_control.estimator / vbs_control.controllers; this node
only wires them to topics. Every ballast command carries the stamp of the depth sample it
answers (the lockstep rule of docs/contracts.md)."""
from __future__ import annotations

import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from vbs_sim.nodes.common import declare_parameters, diagnostic_status, run_node, stamp_to_s
from vbs_sim.profile import load_profile

from vbs_control.controllers import make_controller
from vbs_control.controllers.base import PHASE_SAFE
from vbs_control.estimator import DepthEstimator
from vbs_control.goal_tracker import GoalOutcome, GoalTracker
from vbs_control.nodes import depth_controller_params as spec
from vbs_interfaces.action import GoToDepth
from vbs_interfaces.msg import ActuatorState, BallastCommand, ControllerStatus, TankState
from vbs_interfaces.srv import SetMode
from vbs_sim import topics

MODE_NAMES = {SetMode.Request.MODE_IDLE: "idle", SetMode.Request.MODE_DEPTH: "depth",
              SetMode.Request.MODE_EMERGENCY_SURFACE: "emergency_surface"}
FEEDBACK_PERIOD_S = 0.5   # [s, sim or wall] between action feedback messages


class DepthControllerNode(Node):
    NODE_NAME = "depth_controller"

    def __init__(self):
        super().__init__(self.NODE_NAME)
        # every tuning parameter (units, ranges: depth_controller_params), e.g.
        # -p reference.rate_fraction:=0.8; the gains follow from the model
        self.cfg = p = declare_parameters(self, spec.PARAMETERS, spec.CHECKS)
        self.profile = load_profile(p["profile"])
        self.strategy = p["strategy"]
        self.controller = make_controller(self.strategy, self.profile,
                                          **{s.name: p[s.name] for s in spec.CONTROL})
        self.estimator = DepthEstimator(self.profile, **{
            s.name.removeprefix(spec.ESTIMATOR_PREFIX): p[s.name] for s in spec.ESTIMATOR})
        self.rated_depth_m = float(self.profile.limits.rated_depth_m)

        self.mode = SetMode.Request.MODE_IDLE
        self.setpoint_m = 0.0
        self.last_t_s: float | None = None
        self.last_rate_kg_s = 0.0
        self.pump_energy_j = 0.0
        self.last_output = None
        self.goal: GoalTracker | None = None
        self.goal_handle = None
        self.goal_future = Future()
        self._last_feedback_s = -math.inf
        self._last_diag_s = -math.inf

        self.ballast_pub = self.create_publisher(BallastCommand, topics.BALLAST_COMMAND, 10)
        self.status_pub = self.create_publisher(ControllerStatus, topics.CONTROLLER_STATUS, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(PoseWithCovarianceStamped, topics.DEPTH, self.on_depth, 10)
        self.create_subscription(TankState, topics.TANK, self.on_tank, 10)
        self.create_subscription(ActuatorState, topics.ACTUATOR_STATE, self.on_actuators, 10)
        self.create_subscription(Float64, topics.DEPTH_SETPOINT, self.on_setpoint, 10)
        self.create_service(SetMode, topics.SET_MODE, self.on_set_mode)
        self.create_service(Trigger, topics.EMERGENCY_SURFACE, self.on_emergency)
        self.action = ActionServer(
            self, GoToDepth, topics.GO_TO_DEPTH, execute_callback=self.execute_goal,
            goal_callback=self.on_goal_request, cancel_callback=lambda _g: CancelResponse.ACCEPT,
)
        self.get_logger().info(f"depth controller ready: strategy {self.strategy}, "
                               f"rated depth {self.rated_depth_m:.0f} m")

    # --- sensor path: one control step per depth sample -------------------------------
    def on_depth(self, msg: PoseWithCovarianceStamped):
        t_s = stamp_to_s(msg.header.stamp)
        depth_m = -msg.pose.pose.position.z           # REP-103 ENU: z = -depth
        if self.last_t_s is not None and t_s > self.last_t_s:
            self.estimator.predict(t_s - self.last_t_s, self.last_rate_kg_s)
        self.last_t_s = t_s
        self.estimator.update_depth(depth_m, max(msg.pose.covariance[14], 1e-6))
        est = self.estimator.state
        command = BallastCommand(header=msg.header)
        out = None
        if self.mode == SetMode.Request.MODE_DEPTH:
            out = self.controller.update(t_s, est, self.setpoint_m)
            if out.phase == PHASE_SAFE:
                command.mode = BallastCommand.MODE_EMERGENCY_SURFACE
            else:
                command.mode = BallastCommand.MODE_RATE
                command.rate_kg_s = float(out.rate_kg_s)
        elif self.mode == SetMode.Request.MODE_EMERGENCY_SURFACE:
            command.mode = BallastCommand.MODE_EMERGENCY_SURFACE
        else:
            command.mode = BallastCommand.MODE_IDLE
        self.last_rate_kg_s = command.rate_kg_s
        self.last_output = out
        self.ballast_pub.publish(command)
        self.status_pub.publish(self._status(msg.header, est, out))
        self._track_goal(t_s, est)
        if t_s - self._last_diag_s >= self.cfg["diagnostics_period_s"]:
            self._last_diag_s = t_s
            self._publish_diagnostics(msg.header)

    def on_tank(self, msg: TankState):
        self.estimator.update_water_mass(msg.water_mass_kg,
                                         max(msg.water_mass_variance_kg2, 1e-8))

    def on_actuators(self, msg: ActuatorState):
        self.pump_energy_j = msg.pump_energy_j

    def on_setpoint(self, msg: Float64):
        if not 0.0 <= msg.data <= self.rated_depth_m or math.isnan(msg.data):
            self.get_logger().warning(f"setpoint {msg.data} m refused: outside "
                                      f"[0, {self.rated_depth_m}] m")
            return
        self._set_depth_mode(msg.data)

    def _set_depth_mode(self, depth_m: float):
        if self.mode != SetMode.Request.MODE_DEPTH:
            est = self.estimator.state
            self.controller.reset(est.depth_m, est.velocity_mps, est.net_buoyancy_kg)
            self.controller.set_safe_mode(False)
        self.mode = SetMode.Request.MODE_DEPTH
        self.setpoint_m = depth_m

    # --- services ---------------------------------------------------------------------
    def on_set_mode(self, request, response):
        if request.mode not in MODE_NAMES:
            response.success, response.message = False, f"unknown mode {request.mode}"
            return response
        if request.mode == SetMode.Request.MODE_DEPTH:
            self._set_depth_mode(self.estimator.state.depth_m if self.mode !=
                                 SetMode.Request.MODE_DEPTH else self.setpoint_m)
        else:
            self.mode = request.mode
            self.controller.set_safe_mode(request.mode ==
                                          SetMode.Request.MODE_EMERGENCY_SURFACE)
        response.success, response.message = True, f"mode {MODE_NAMES[request.mode]}"
        self.get_logger().info(response.message)
        return response

    def on_emergency(self, _request, response):
        self.mode = SetMode.Request.MODE_EMERGENCY_SURFACE
        self.controller.set_safe_mode(True)
        self.get_logger().warning("EMERGENCY SURFACE: draining ballast (latched until idle)")
        response.success, response.message = True, "emergency surface engaged"
        return response

    # --- GoToDepth action -------------------------------------------------------------
    def on_goal_request(self, goal):
        if not 0.0 <= goal.target_depth_m <= self.rated_depth_m:
            self.get_logger().warning(f"goal {goal.target_depth_m} m rejected: outside "
                                      f"[0, {self.rated_depth_m}] m")
            return GoalResponse.REJECT
        if self.mode == SetMode.Request.MODE_EMERGENCY_SURFACE:
            self.get_logger().warning("goal rejected: emergency surface is latched")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def execute_goal(self, goal_handle):
        """Runs as a task of the single-threaded executor: it waits on a future that the
        depth callback completes, so no thread blocks while the goal is active."""
        g = goal_handle.request
        tolerance = g.tolerance_m or self.cfg["default_tolerance_m"]
        timeout = g.timeout_s or self.cfg["default_timeout_s"]
        if self.goal is not None and not self.goal_future.done():
            self.goal_future.set_result(GoalOutcome(True, False, "preempted by a newer goal"))
        # no depth sample yet (real time, sensors still starting): the clock starts at the first
        start_t = self.last_t_s if self.last_t_s is not None else math.nan
        tracker = GoalTracker(g.target_depth_m, tolerance, g.hold_time_s, timeout,
                              start_t, self.estimator.state.depth_m, self.pump_energy_j)
        future = Future()
        self.goal, self.goal_handle, self.goal_future = tracker, goal_handle, future
        self._last_feedback_s = -math.inf
        self._set_depth_mode(g.target_depth_m)
        outcome = await future
        if self.goal is tracker:
            self.goal, self.goal_handle = None, None
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif outcome.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        self.get_logger().info(f"goal {g.target_depth_m:.1f} m: {outcome.message}")
        return self._result(tracker, outcome.success, outcome.message)

    def _track_goal(self, t_s: float, est):
        """Advance the active goal with this depth sample (depth callback)."""
        tracker, handle = self.goal, self.goal_handle
        if tracker is None or self.goal_future.done():
            return
        if math.isnan(tracker.start_t_s):
            tracker.start_t_s = t_s
        outcome = tracker.update(t_s, est.depth_m, self.pump_energy_j)
        if handle.is_cancel_requested:
            outcome = GoalOutcome(True, False, "canceled")
        if outcome.done:
            self.goal_future.set_result(outcome)
        elif tracker.elapsed_s - self._last_feedback_s >= FEEDBACK_PERIOD_S:
            self._last_feedback_s = tracker.elapsed_s
            handle.publish_feedback(GoToDepth.Feedback(
                current_depth_m=tracker.depth_m, depth_error_m=tracker.error_m,
                heave_velocity_mps=est.velocity_mps, elapsed_s=tracker.elapsed_s,
                phase=tracker.phase))

    @staticmethod
    def _result(tracker: GoalTracker, success: bool, message: str) -> GoToDepth.Result:
        return GoToDepth.Result(
            success=success, message=message, final_depth_m=tracker.depth_m,
            final_error_m=tracker.error_m, arrival_time_s=tracker.arrival_time_s,
            elapsed_s=tracker.elapsed_s, overshoot_m=tracker.overshoot_m,
            pump_energy_j=tracker.energy_j)

    # --- outputs ----------------------------------------------------------------------
    def _status(self, header, est, out) -> ControllerStatus:
        s = ControllerStatus(header=header, strategy=self.strategy, mode=self.mode,
                             setpoint_depth_m=self.setpoint_m,
                             estimated_depth_m=est.depth_m, estimated_velocity_mps=est.velocity_mps,
                             estimated_net_buoyancy_kg=est.net_buoyancy_kg,
                             depth_error_m=est.depth_m - self.setpoint_m,
                             commanded_rate_kg_s=self.last_rate_kg_s)
        if out is not None:
            s.reference_depth_m = float(out.reference_depth_m)
            s.reference_velocity_mps = float(out.reference_velocity_mps)
            s.saturated = bool(out.saturated)
        return s

    def _publish_diagnostics(self, header):
        level, message = DiagnosticStatus.OK, MODE_NAMES[self.mode]
        if self.mode == SetMode.Request.MODE_EMERGENCY_SURFACE:
            level, message = DiagnosticStatus.WARN, "emergency surface latched"
        est = self.estimator.state
        status = diagnostic_status("vbs: depth_controller", level, message, (
            ("strategy", self.strategy), ("setpoint_m", f"{self.setpoint_m:.3f}"),
            ("estimated_depth_m", f"{est.depth_m:.3f}"),
            ("estimated_velocity_mps", f"{est.velocity_mps:.4f}"),
            ("estimated_net_buoyancy_kg", f"{est.net_buoyancy_kg:.4f}")), hardware_id="vbs")
        self.diag_pub.publish(DiagnosticArray(header=header, status=[status]))


def main() -> int:
    # single-threaded: ~3x the message rate of the multi-threaded executor
    return run_node(DepthControllerNode)


if __name__ == "__main__":
    sys.exit(main())
