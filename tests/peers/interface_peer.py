"""A second process for tests/test_interfaces_exchange.py: echoes every vbs_interfaces
message type from ``echo_in/<Type>`` to ``echo_out/<Type>``, serves SetMode, Calibrate and
InjectFault,
and runs a GoToDepth action server that sends feedback and a result computed from the goal."""
import sys
import time

import rclpy
from rclpy.action import ActionServer
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

import vbs_interfaces.msg as vmsg
from vbs_interfaces.action import GoToDepth
from vbs_interfaces.srv import Calibrate, InjectFault, SetMode

MESSAGE_TYPES = [
    vmsg.BallastCommand, vmsg.PumpCommand, vmsg.ValveCommand, vmsg.TankState,
    vmsg.VehicleState, vmsg.UnoTelemetry, vmsg.ControllerStatus, vmsg.ActuatorState,
    vmsg.GoalEvent,
]


class InterfacePeer(Node):
    def __init__(self):
        super().__init__("interface_peer")
        self._echo_publishers = {}
        for msg_type in MESSAGE_TYPES:
            name = msg_type.__name__
            pub = self.create_publisher(msg_type, f"echo_out/{name}", 10)
            self._echo_publishers[name] = pub
            self.create_subscription(msg_type, f"echo_in/{name}", pub.publish, 10)
        self.create_service(SetMode, "set_mode", self._on_set_mode)
        self.create_service(Calibrate, "calibrate", self._on_calibrate)
        self.create_service(InjectFault, "inject_fault", self._on_inject_fault)
        self._action = ActionServer(self, GoToDepth, "go_to_depth", self._on_goal)
        self.get_logger().info("interface peer ready")

    def _on_set_mode(self, request, response):
        response.success = request.mode <= SetMode.Request.MODE_EMERGENCY_SURFACE
        response.message = f"mode {request.mode}"
        return response

    def _on_calibrate(self, request, response):
        response.success = True
        response.values = [float(request.kind), request.known_volume_l * 2.0]
        response.calibration_file = "/tmp/calibration.yaml"
        return response

    def _on_inject_fault(self, request, response):
        response.success = request.kind == InjectFault.Request.KIND_LEAK
        response.message = f"kind {request.kind} value {request.value} for {request.duration_s} s"
        return response

    def _on_goal(self, goal_handle):
        target = goal_handle.request.target_depth_m
        time.sleep(0.5)   # let the client's feedback subscription match (volatile topic)
        for i in range(3):
            feedback = GoToDepth.Feedback()
            feedback.current_depth_m = target * (i + 1) / 3.0
            feedback.depth_error_m = feedback.current_depth_m - target
            feedback.phase = "travel"
            goal_handle.publish_feedback(feedback)
            time.sleep(0.1)
        # rclpy's ActionClient drops feedback that arrives after the result: let it land
        time.sleep(0.5)
        goal_handle.succeed()
        result = GoToDepth.Result()
        result.success = True
        result.final_depth_m = target
        result.start_stamp.sec = 7
        result.energy_eq19_j = 12.5
        result.message = "echo"
        return result


def main():
    rclpy.init(args=sys.argv)
    node = InterfacePeer()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
