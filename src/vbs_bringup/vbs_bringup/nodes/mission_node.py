"""Mission node: runs a mission file leg by leg through the controller's GoToDepth action,
shows progress, writes the live per-leg results as JSON and exits (0 when every leg
succeeded), which tells the launcher that the run is over."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from vbs_sim.nodes.common import declare_parameters, run_node

from vbs_bringup.mission import load_mission
from vbs_bringup.nodes import mission_params
from vbs_interfaces.action import GoToDepth
from vbs_sim import topics

PROGRESS_PERIOD_S = 5.0  # [s, node clock] between progress lines


class MissionNode(Node):
    NODE_NAME = "mission"

    def __init__(self):
        super().__init__(self.NODE_NAME)
        p = declare_parameters(self, mission_params.PARAMETERS, mission_params.CHECKS)
        self.mission = load_mission(p["mission"])     # MissionError: one line, exit 2
        self.result_file = p["result_file"]
        self.server_timeout_s = p["server_timeout_s"]
        self.client = ActionClient(self, GoToDepth, topics.GO_TO_DEPTH)
        self.results: list[dict] = []
        self._last_progress_s = -PROGRESS_PERIOD_S
        self._leg_index = 0

    def run(self, executor) -> int:
        """Run every leg in order; exit status 0 when all succeeded, else (also when
        interrupted) 1."""
        executor.add_node(self)
        try:
            return 0 if self._run_legs() else 1
        except (KeyboardInterrupt, ExternalShutdownException):
            return 1

    def _run_legs(self) -> bool:
        if not self.client.wait_for_server(timeout_sec=self.server_timeout_s):
            self.get_logger().error(f"no '{topics.GO_TO_DEPTH}' action server")
            return False
        m = self.mission
        self.get_logger().info(f"mission '{m.name}': {m.description} ({len(m.legs)} legs)")
        for self._leg_index, leg in enumerate(m.legs):
            result = self._run_leg(leg)
            self.results.append(result)
            if not result["success"]:
                self.get_logger().error(f"leg {self._leg_index + 1} failed: {result['message']}")
                break
        self._write_results()
        return len(self.results) == len(m.legs) and all(r["success"] for r in self.results)

    def _run_leg(self, leg) -> dict:
        goal = GoToDepth.Goal(target_depth_m=leg.depth_m, hold_time_s=leg.hold_s,
                              tolerance_m=self.mission.tolerance_m,
                              timeout_s=self.mission.leg_timeout_s)
        self.get_logger().info(
            f"leg {self._leg_index + 1}/{len(self.mission.legs)}: go to {leg.depth_m:.1f} m, "
            f"hold {leg.hold_s:.0f} s")
        # take the pending /clock messages first: in simulated time the clock only moves
        # when its subscription is served, and nothing spun it while we waited
        for _ in range(200):
            self.executor.spin_once(timeout_sec=0.0)
        started = self.get_clock().now()
        send = self.client.send_goal_async(goal, feedback_callback=self._on_feedback)
        self.executor.spin_until_future_complete(send)
        handle = send.result()
        if handle is None or not handle.accepted:
            return {"leg": self._leg_index + 1, "target_depth_m": leg.depth_m,
                    "success": False, "message": "goal rejected"}
        done = handle.get_result_async()
        self.executor.spin_until_future_complete(done)
        r = done.result().result
        return {
            "leg": self._leg_index + 1, "target_depth_m": leg.depth_m, "hold_s": leg.hold_s,
            "success": bool(r.success), "message": r.message,
            "start_time_s": started.nanoseconds * 1e-9,
            "arrival_time_s": r.arrival_time_s, "elapsed_s": r.elapsed_s,
            "final_depth_m": r.final_depth_m, "final_error_m": r.final_error_m,
            "overshoot_m": r.overshoot_m, "pump_energy_j": r.pump_energy_j,
        }

    def _on_feedback(self, msg):
        f = msg.feedback
        now_s = self.get_clock().now().nanoseconds * 1e-9
        if now_s - self._last_progress_s >= PROGRESS_PERIOD_S:
            self._last_progress_s = now_s
            leg = self.mission.legs[self._leg_index]
            self.get_logger().info(
                f"PROGRESS leg {self._leg_index + 1}/{len(self.mission.legs)} "
                f"target {leg.depth_m:.1f} m | depth {f.current_depth_m:6.2f} m | "
                f"w {f.heave_velocity_mps:+.2f} m/s | {f.phase} | t {f.elapsed_s:6.1f} s")

    def _write_results(self):
        if self.result_file:
            Path(self.result_file).parent.mkdir(parents=True, exist_ok=True)
            Path(self.result_file).write_text(json.dumps(
                {"mission": self.mission.name, "legs": self.results}, indent=2))


def main() -> int:
    return run_node(MissionNode)


if __name__ == "__main__":
    sys.exit(main())
