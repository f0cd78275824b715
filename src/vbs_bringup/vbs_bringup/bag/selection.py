"""Which topics of a graph (or of a bag) to record or replay, and how to rename them."""
from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass


def is_hidden(topic: str) -> bool:
    """A ROS hidden name: some token starts with ``_`` (rosbag2 skips these by default)."""
    return any(token.startswith("_") for token in topic.split("/") if token)


@dataclass(frozen=True)
class TopicFilter:
    """Topic selection. A topic is taken when it is listed in ``topics`` (if any are), matches
    ``include_regex`` (full match), does not match ``exclude_regex``, and is not hidden (unless
    ``include_hidden``, as rosbag2: an action's ``_action/feedback`` and ``_action/status``
    are hidden topics)."""

    include_regex: str = ".*"
    exclude_regex: str = ""
    topics: tuple[str, ...] = ()
    include_hidden: bool = False

    def __post_init__(self) -> None:
        for name in ("include_regex", "exclude_regex"):
            try:
                re.compile(getattr(self, name))
            except re.error as exc:
                raise ValueError(f"{name} {getattr(self, name)!r} is not a valid regular "
                                 f"expression: {exc}") from None

    def matches(self, topic: str) -> bool:
        if self.topics and topic not in self.topics:
            return False
        if not re.fullmatch(self.include_regex, topic):
            return False
        if self.exclude_regex and re.fullmatch(self.exclude_regex, topic):
            return False
        return self.include_hidden or not is_hidden(topic)


def resolve_topic(name: str, namespace: str) -> str:
    """A relative topic name under a namespace (``depth`` in ``/vbs`` -> ``/vbs/depth``)."""
    if name.startswith("/") or not namespace:
        return name if name.startswith("/") else "/" + name
    return namespace.rstrip("/") + "/" + name


def parse_remaps(remaps: Sequence[str]) -> dict[str, str]:
    """``["/vbs/depth:=/other/depth", ...]`` -> mapping. Raises ValueError naming the entry."""
    mapping: dict[str, str] = {}
    for entry in remaps:
        if not entry:
            continue
        src, sep, dst = entry.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"remap {entry!r} is not of the form 'from:=to'")
        mapping[src] = dst
    return mapping
