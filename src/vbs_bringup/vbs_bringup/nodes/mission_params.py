"""The mission node's parameters: one table, no ROS."""
from __future__ import annotations

from vbs_sim.parameters import ParamSpec

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("mission", "default_dive", doc="mission YAML path or bundled mission name"),
    ParamSpec("result_file", "",
              doc="where to write the per-leg results as JSON ('' = do not write)"),
    ParamSpec("server_timeout_s", 60.0, "s, wall", 0.0,
              doc="how long to wait for the go_to_depth action server"),
    ParamSpec("goal_response_timeout_s", 10.0, "s, wall", 0.0, lo_open=True,
              doc="a goal request not accepted or rejected within this is sent again (a "
                  "request to a respawned server DDS has not matched yet is lost)"),
    ParamSpec("state_file", "", doc="where the node keeps its progress (the leg it runs) to "
                                    "resume from after a respawn ('' = none; the launcher "
                                    "sets runs/<run>/state/mission.json)"),
)
CHECKS = ()
