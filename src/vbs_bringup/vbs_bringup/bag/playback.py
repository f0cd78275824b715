"""When to publish each message of a bag on replay (no rclpy): original speed, scaled, or as
fast as possible, from a start offset, once or in a loop."""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from vbs_sim.parameters import check_fields, param

from .reader import BagMessage


@dataclass(frozen=True)
class PlaybackOptions:
    rate: float = param(1.0, "-", 0.0,
                        doc="bag seconds per wall second; 0 = as fast as possible")
    start_offset_s: float = param(0.0, "s", 0.0, doc="bag time skipped at the start")
    loop: bool = param(False, doc="start again at the end")

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Scheduled:
    wall_offset_s: float   # [s] after the start of this pass; 0 for every message when rate=0
    message: BagMessage
    pass_index: int        # 0 for the first pass, 1.. when looping


def schedule(messages: Iterable[BagMessage], bag_start_ns: int, options: PlaybackOptions,
             passes: int | None = None) -> Iterator[Scheduled]:
    """Scheduled messages in log-time order. ``messages`` is re-iterated for each loop pass
    (give a list or a re-iterable); ``passes`` caps the passes when looping (None = forever)."""
    first_ns = bag_start_ns + int(options.start_offset_s * 1e9)
    pass_index = 0
    while True:
        for m in messages:
            if m.log_time_ns < first_ns:
                continue
            offset_s = 0.0 if options.rate == 0 else (m.log_time_ns - first_ns) / 1e9 / options.rate
            yield Scheduled(offset_s, m, pass_index)
        pass_index += 1
        if not options.loop or (passes is not None and pass_index >= passes):
            return
