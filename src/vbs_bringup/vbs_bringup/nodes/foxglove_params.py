"""The foxglove node's parameters: one table, no ROS."""
from __future__ import annotations

from vbs_sim.parameters import ParamSpec

from vbs_sim import topics

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("host", "127.0.0.1",
              doc="address the Foxglove WebSocket server binds to (0.0.0.0: every interface)"),
    ParamSpec("port", 8765, "-", 0, 65535, doc="its TCP port; 0 = any free port (logged)"),
    ParamSpec("include_regex", ".*", doc="advertise topics that fully match this"),
    ParamSpec("exclude_regex", "", doc="do not advertise topics that fully match this"),
    ParamSpec("include_hidden", False,
              doc="also advertise hidden topics (a name token starting with _, e.g. action "
                  "feedback)"),
    ParamSpec("client_publish_topics", [topics.DEPTH_SETPOINT],
              doc="topics a client (a Foxglove Publish panel) may publish to, relative names "
                  "in the node's namespace; each must exist in the graph (its type is the "
                  "graph's)"),
    ParamSpec("services", [topics.EMERGENCY_SURFACE, topics.SET_MODE],
              doc="ROS services offered to clients (Foxglove Service Call panel), relative "
                  "names in the node's namespace; advertised once they exist in the graph"),
    ParamSpec("service_timeout_s", 5.0, "s, wall", 0.0, lo_open=True,
              doc="how long a client's service call waits for the ROS service's answer"),
    ParamSpec("discovery_period_s", 0.5, "s, wall", 0.0, lo_open=True,
              doc="how often the graph is polled for new topics and services"),
    ParamSpec("queue_depth", 100, "messages", 1,
              doc="history depth of the forwarding subscriptions"),
    ParamSpec("message_backlog", 1024, "messages", 1,
              doc="messages buffered per client before the oldest is dropped (a slow client "
                  "never slows the graph)"),
)
CHECKS = ()
