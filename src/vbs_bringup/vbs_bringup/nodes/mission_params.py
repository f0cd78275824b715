"""The mission node's parameters: one table, no ROS."""
from __future__ import annotations

from vbs_sim.parameters import ParamSpec

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("mission", "default_dive", doc="mission YAML path or bundled mission name"),
    ParamSpec("result_file", "",
              doc="where to write the per-leg results as JSON ('' = do not write)"),
    ParamSpec("server_timeout_s", 60.0, "s, wall", 0.0,
              doc="how long to wait for the go_to_depth action server"),
)
CHECKS = ()
