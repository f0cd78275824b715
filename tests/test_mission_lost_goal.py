"""The mission node against an action server in this test process: a goal that is accepted
and then never heard of again (no feedback, no result, no GoalEvent: a controller killed
right after accepting, before it saved the goal for its respawn) is sent again; the run
does not wait forever."""
from __future__ import annotations

import json
import threading

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from rclpy.action import ActionServer  # noqa: E402
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402

from vbs_interfaces.action import GoToDepth  # noqa: E402
from vbs_sim import topics  # noqa: E402

MISSION = """name: lost_goal
description: one leg
tolerance_m: 0.5
leg_timeout_s: 60.0
legs:
  - {depth_m: 2.0, hold_s: 0.0}
"""


def test_an_accepted_goal_that_is_never_heard_of_again_is_sent_again(ros, start_python,
                                                                     tmp_path):
    goals: list[float] = []
    release = threading.Event()

    def execute(handle):
        goals.append(handle.request.target_depth_m)
        result = GoToDepth.Result()
        if len(goals) == 1:            # the "dead" controller: silent until the test ends
            release.wait(60.0)
            handle.abort()
            return result
        handle.succeed()
        result.success, result.message = True, "arrived"
        result.final_depth_m = handle.request.target_depth_m
        return result

    server = ActionServer(ros.node, GoToDepth, topics.GO_TO_DEPTH, execute,
                          callback_group=ReentrantCallbackGroup())
    mission = tmp_path / "lost_goal.yaml"
    mission.write_text(MISSION)
    result_file = tmp_path / "mission.json"
    try:
        node = start_python("-m", "vbs_bringup.nodes.mission_node", "--ros-args",
                            "-p", f"mission:={mission}", "-p", f"result_file:={result_file}",
                            name="mission")
        # lost after FEEDBACK_LOST_S (5 s) without feedback, then sent again
        assert node.proc.wait(timeout=60) == 0, node.output()
    finally:
        release.set()
        server.destroy()
    assert goals == [2.0, 2.0]
    assert "the goal died with the controller" in node.output()
    legs = json.loads(result_file.read_text())["legs"]
    assert [(leg["success"], leg["resent"]) for leg in legs] == [(True, 1)], legs
