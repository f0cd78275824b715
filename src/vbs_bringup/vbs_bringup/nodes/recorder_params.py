"""The recorder node's parameters: one table, no ROS (the writer's own options are
``bag.writer.WriterOptions``' fields, their ranges stated there)."""
from __future__ import annotations

import dataclasses

from vbs_sim.parameters import REQUIRED, ParamSpec, specs_of

from vbs_bringup.bag.writer import WriterOptions
from vbs_sim import topics

WRITER = {s.name: s for s in specs_of(WriterOptions)}

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("output", REQUIRED, kind="string",
              doc="bag folder to create (must not exist or be empty)"),
    ParamSpec("namespace", "", doc="record only topics under this namespace (and "
                                   "global_topics); empty = the whole graph"),
    ParamSpec("global_topics", [topics.CLOCK, topics.DIAGNOSTICS],
              doc="absolute topics recorded besides the namespace"),
    ParamSpec("topics", [""], doc="explicit topic list (relative names resolve in namespace); "
                                  "empty = all"),
    ParamSpec("include_regex", ".*", doc="record topics that fully match this"),
    ParamSpec("exclude_regex", "", doc="skip topics that fully match this"),
    ParamSpec("include_hidden", False, doc="record hidden topics (a name token starting with _)"),
    ParamSpec("include_action_topics", True,
              doc="record the actions' feedback and status topics even when hidden topics "
                  "are not"),
    WRITER["chunk_size_bytes"],
    WRITER["flush_period_s"],
    dataclasses.replace(WRITER["max_file_size_bytes"], name="max_bag_size_bytes"),
    WRITER["compression"],
    ParamSpec("discovery_period_s", 0.2, "s", 0.0, lo_open=True,
              doc="how often the graph is polled for new topics"),
    ParamSpec("drain_quiet_s", 0.3, "s", 0.0,
              doc="on shutdown, keep taking queued messages until none arrived for this long"),
    ParamSpec("drain_timeout_s", 5.0, "s", 0.0, doc="upper bound of that drain"),
    ParamSpec("queue_depth", 1000, "messages", 1,
              doc="subscription history depth: bursts wait in the queue instead of being "
                  "dropped"),
)
CHECKS = ()
