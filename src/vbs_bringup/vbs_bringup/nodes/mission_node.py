"""Mission node: runs a mission file leg by leg through the controller's GoToDepth action,
shows progress, writes the live per-leg results as JSON and exits (0 when every leg
succeeded, 1 when one failed), which tells the launcher that the run is over.

With a ``state_file`` it keeps its progress there (the leg it runs, the results so far) and
a respawned mission resumes at that leg (it sends the leg's goal again: the controller takes
the newer goal). Any other exit (a crash: status 70, a signal) is a death the launcher
respawns it from.

A goal that dies with the controller (killed and respawned: its action server and the
goal's result went with it) is sent again: the respawned controller publishes GoalEvent
ABORTED for it on ``controller/goals`` and holds the goal's setpoint. When no result follows
that event within ``LOST_RESULT_WAIT_S``, or the goal's feedback (every 0.5 s) stopped, or
never came, for ``FEEDBACK_LOST_S`` of the node's clock since the goal was accepted (the
event may go out before the mission's subscription has matched the new publisher, and a
controller killed right after accepting never saved the goal, so none comes), the mission
waits for the server and sends the
leg's goal again (at most ``MAX_LEG_RESENDS`` times a leg); a goal request that gets no
answer within ``goal_response_timeout_s`` (sent to a server not matched yet) is sent again.
"""
from __future__ import annotations

import json
import sys
import time
import traceback
from pathlib import Path

from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from vbs_sim.nodes.common import declare_parameters, run_node

from vbs_bringup.mission import load_mission
from vbs_bringup.nodes import mission_params
from vbs_interfaces.action import GoToDepth
from vbs_interfaces.msg import GoalEvent
from vbs_sim import topics

PROGRESS_PERIOD_S = 5.0  # [s, node clock] between progress lines
CRASH_EXIT = 70          # EX_SOFTWARE: not a result of the mission, a death to respawn from
LOST_RESULT_WAIT_S = 3.0  # [s, wall] an aborted goal's result awaited
FEEDBACK_LOST_S = 5.0     # [s, node clock: sim or wall] without feedback: the goal is lost
MAX_LEG_RESENDS = 5       # a leg's goal sent again at most this often (controller restarts)


class MissionNode(Node):
    NODE_NAME = "mission"

    def __init__(self):
        super().__init__(self.NODE_NAME)
        p = declare_parameters(self, mission_params.PARAMETERS, mission_params.CHECKS)
        self.mission = load_mission(p["mission"])     # MissionError: one line, exit 2
        self.result_file = p["result_file"]
        self.server_timeout_s = p["server_timeout_s"]
        self.goal_response_timeout_s = p["goal_response_timeout_s"]
        self.client = ActionClient(self, GoToDepth, topics.GO_TO_DEPTH)
        self.state_file = Path(p["state_file"]) if p["state_file"] else None
        self.results: list[dict] = []
        self._last_progress_s = -PROGRESS_PERIOD_S
        self._leg_index = 0
        self._aborted: set[str] = set()    # goal ids a GoalEvent ABORTED named
        self._feedback_at = (0.0, 0.0)    # last feedback (or acceptance) [s]: node, wall
        self.create_subscription(GoalEvent, topics.CONTROLLER_GOALS, self._on_goal_event, 50)
        self._first_leg = self._resume()

    def _resume(self) -> int:
        """The leg to start with: 0, or where a state file of this mission says."""
        if self.state_file is None or not self.state_file.exists():
            return 0
        try:
            state = json.loads(self.state_file.read_text())
            if state.get("mission") != self.mission.name:
                return 0
            leg, results = int(state["leg"]), list(state["results"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            self.get_logger().warning(f"state file {self.state_file} unreadable ({exc}): "
                                      "starting from leg 1")
            return 0
        self.results = results
        self.get_logger().warning(f"resuming mission '{self.mission.name}' at leg {leg + 1}/"
                                  f"{len(self.mission.legs)} (state file {self.state_file})")
        return leg

    def _save_state(self, leg: int) -> None:
        if self.state_file is None:
            return
        self.state_file.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.state_file.with_name(self.state_file.name + ".tmp")
        tmp.write_text(json.dumps({"mission": self.mission.name, "leg": leg,
                                   "results": self.results}))
        tmp.replace(self.state_file)

    def run(self, executor) -> int:
        """Run every leg in order; exit status 0 when all succeeded, else (also when
        interrupted) 1."""
        executor.add_node(self)
        try:
            return 0 if self._run_legs() else 1
        except (KeyboardInterrupt, ExternalShutdownException):
            return 1
        except Exception:   # a bug, not the mission's result: say so, and be respawned
            self.get_logger().error(f"mission crashed:\n{traceback.format_exc()}")
            return CRASH_EXIT

    def _run_legs(self) -> bool:
        if not self.client.wait_for_server(timeout_sec=self.server_timeout_s):
            self.get_logger().error(f"no '{topics.GO_TO_DEPTH}' action server")
            return False
        m = self.mission
        self.get_logger().info(f"mission '{m.name}': {m.description} ({len(m.legs)} legs)")
        for index in range(self._first_leg, len(m.legs)):
            self._leg_index = index
            self._save_state(index)
            result = self._run_leg(m.legs[self._leg_index])
            self.results.append(result)
            self._save_state(self._leg_index + 1)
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
        for attempt in range(MAX_LEG_RESENDS + 1):
            send = self.client.send_goal_async(goal, feedback_callback=self._on_feedback)
            self.executor.spin_until_future_complete(send,
                                                     timeout_sec=self.goal_response_timeout_s)
            if not send.done():
                # a request to a server DDS has not matched yet is lost (a respawned
                # controller's, while the killed one's entities linger in the graph)
                self.get_logger().warning(
                    f"leg {self._leg_index + 1}: no answer to the goal within "
                    f"{self.goal_response_timeout_s:g} s; sending it again")
                continue
            handle = send.result()
            if handle is None or not handle.accepted:
                return {"leg": self._leg_index + 1, "target_depth_m": leg.depth_m,
                        "success": False, "message": "goal rejected"}
            done = handle.get_result_async()
            if self._wait_result(done, bytes(handle.goal_id.uuid).hex()):
                break
            self.get_logger().warning(
                f"leg {self._leg_index + 1}: the goal died with the controller (no result); "
                f"sending it again ({attempt + 1}/{MAX_LEG_RESENDS})")
            if not self.client.wait_for_server(timeout_sec=self.server_timeout_s):
                return {"leg": self._leg_index + 1, "target_depth_m": leg.depth_m,
                        "success": False, "message": "the action server did not come back"}
        else:
            return {"leg": self._leg_index + 1, "target_depth_m": leg.depth_m, "success": False,
                    "message": f"goal lost {MAX_LEG_RESENDS + 1} times"}
        r = done.result().result
        return {
            "leg": self._leg_index + 1, "target_depth_m": leg.depth_m, "hold_s": leg.hold_s,
            "success": bool(r.success), "message": r.message,
            "start_time_s": started.nanoseconds * 1e-9,
            "arrival_time_s": r.arrival_time_s, "elapsed_s": r.elapsed_s,
            "final_depth_m": r.final_depth_m, "final_error_m": r.final_error_m,
            "overshoot_m": r.overshoot_m, "pump_energy_j": r.pump_energy_j,
            "resent": attempt,
        }

    def _wait_result(self, done, goal_id: str) -> bool:
        """Spin until the result arrives (True), or the goal is lost (False): ABORTED on
        controller/goals with no result for LOST_RESULT_WAIT_S, or no feedback for
        FEEDBACK_LOST_S of the node's clock and LOST_RESULT_WAIT_S of wall time, counted
        from the goal's acceptance until its first feedback. In simulated time the node's
        clock stops with the plant, so a paused simulation loses no goal."""
        self._feedback_at = (self._now_s(), time.monotonic())
        aborted_at = None
        while not done.done():
            self.executor.spin_until_future_complete(done, timeout_sec=0.5)
            if done.done():
                break
            if goal_id in self._aborted and aborted_at is None:
                aborted_at = time.monotonic()
            if aborted_at is not None and time.monotonic() - aborted_at >= LOST_RESULT_WAIT_S:
                return False
            node_s, wall_s = self._feedback_at
            if (self._now_s() - node_s >= FEEDBACK_LOST_S
                    and time.monotonic() - wall_s >= LOST_RESULT_WAIT_S):
                return False
        return True

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_goal_event(self, msg) -> None:
        if msg.event == GoalEvent.EVENT_ABORTED:
            self._aborted.add(msg.goal_id)

    def _on_feedback(self, msg):
        f = msg.feedback
        now_s = self._now_s()
        self._feedback_at = (now_s, time.monotonic())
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
