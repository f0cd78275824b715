"""The replay node's parameters: one table, no ROS (playback's own options are
``bag.playback.PlaybackOptions``' fields, their ranges stated there)."""
from __future__ import annotations

from vbs_sim.parameters import REQUIRED, ParamSpec, specs_of

from vbs_bringup.bag.playback import PlaybackOptions

PLAYBACK = {s.name: s for s in specs_of(PlaybackOptions)}

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("bag", REQUIRED, kind="string", doc="bag folder, .mcap file or run folder to replay"),
    PLAYBACK["rate"],
    PLAYBACK["start_offset_s"],
    PLAYBACK["loop"],
    ParamSpec("topics", [""], doc="replay only these topics; empty = all"),
    ParamSpec("include_regex", ".*", doc="replay topics that fully match this"),
    ParamSpec("exclude_regex", "", doc="skip topics that fully match this"),
    ParamSpec("remap", [""], doc="renames 'from:=to' applied on publishing"),
    ParamSpec("publish_clock", False, doc="publish /clock from the bag time (the recorded "
                                          "/clock topic is then not replayed)"),
    ParamSpec("clock_rate_hz", 100.0, "Hz", 0.0, lo_open=True,
              doc="/clock publish rate between messages"),
    ParamSpec("wait_for_subscribers_s", 0.0, "s", 0.0,
              doc="wait up to this long for every publisher to match a subscriber first"),
    ParamSpec("queue_depth", 1000, "messages", 1, doc="publisher history depth"),
    ParamSpec("linger_s", 0.5, "s", 0.0,
              doc="keep the publishers after the last message so reliable deliveries complete"),
)
CHECKS = ()
