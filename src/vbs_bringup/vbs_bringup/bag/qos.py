"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), without rclpy.

rosbag2 metadata version 9 writes each policy by its rmw name (``reliable``, ``keep_last``
...) and durations as ``{sec, nsec}``; versions <= 8 wrote the policies as integers. Both
forms are read. The recorder converts rclpy's QoSProfile into :class:`QosProfile`; the
replay node converts back.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import yaml

DURATION_INFINITE_NS = 9_223_372_036_854_775_807  # RMW_DURATION_INFINITE {9223372036, 854775807}
_NS_PER_S = 1_000_000_000

# rmw enum values (rmw/types.h) -> rmw_qos_*_policy_to_str names, for reading version <= 8
HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
              "best_available")


class QosError(ValueError):
    """An offered_qos_profiles entry could not be understood."""


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile of a publisher (as seen through discovery)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = DURATION_INFINITE_NS
    lifespan_ns: int = DURATION_INFINITE_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict:
        """The rosbag2 (metadata version 9) mapping, keys in rosbag2's order."""
        return {
            "history": self.history,
            "depth": int(self.depth),
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration_dict(self.deadline_ns),
            "lifespan": _duration_dict(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration_dict(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions),
        }

    @classmethod
    def from_dict(cls, item: dict) -> QosProfile:
        """Read one entry of offered_qos_profiles (version 9 names or version <= 8 ints)."""
        try:
            return cls(
                history=_policy(item["history"], HISTORY, "history"),
                depth=int(item["depth"]),
                reliability=_policy(item["reliability"], RELIABILITY, "reliability"),
                durability=_policy(item["durability"], DURABILITY, "durability"),
                deadline_ns=_duration_ns(item["deadline"]),
                lifespan_ns=_duration_ns(item["lifespan"]),
                liveliness=_policy(item["liveliness"], LIVELINESS, "liveliness"),
                liveliness_lease_duration_ns=_duration_ns(item["liveliness_lease_duration"]),
                avoid_ros_namespace_conventions=bool(item["avoid_ros_namespace_conventions"]),
            )
        except (KeyError, TypeError) as exc:
            raise QosError(f"offered_qos_profiles entry {item!r} lacks or mistypes {exc}") from None


def _duration_dict(ns: int) -> dict:
    return {"sec": int(ns) // _NS_PER_S, "nsec": int(ns) % _NS_PER_S}


def _duration_ns(value: dict) -> int:
    return int(value["sec"]) * _NS_PER_S + int(value["nsec"])


def _policy(value: str | int, names: Sequence[str], what: str) -> str:
    if isinstance(value, bool):
        raise QosError(f"QoS {what} {value!r} is neither an rmw name nor an rmw enum value")
    if isinstance(value, int):
        if 0 <= value < len(names):
            return names[value]
        raise QosError(f"QoS {what} enum value {value} is outside 0..{len(names) - 1}")
    text = str(value).lower()
    if text not in names:
        raise QosError(f"QoS {what} {value!r} is not one of {', '.join(names)}")
    return text


def profiles_to_yaml(profiles: Iterable[QosProfile]) -> str:
    """offered_qos_profiles as the YAML text rosbag2 puts in the MCAP channel metadata."""
    items = [p.to_dict() for p in profiles]
    if not items:
        return ""
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False).rstrip("\n")


def profiles_from_yaml(value: str | list | None) -> list[QosProfile]:
    """Parse offered_qos_profiles from channel metadata (YAML text) or metadata.yaml (list)."""
    if not value:
        return []
    items = yaml.safe_load(value) if isinstance(value, str) else value
    if not isinstance(items, list):
        raise QosError(f"offered_qos_profiles is not a YAML sequence: {value!r}")
    return [QosProfile.from_dict(item) for item in items]


def adapt_offers(profiles: Sequence[QosProfile], default_depth: int) -> QosProfile:
    """One QoS that connects to all the given publisher offers (rosbag2's adapt_request_to_offers
    for recording, adapt_offer_to_recorded_offers for replay): reliable / transient_local only
    when every offer is; history keep_last of default_depth (DDS does not carry history)."""
    if not profiles:
        return QosProfile(depth=default_depth)
    reliable = all(p.reliability == "reliable" for p in profiles)
    transient = all(p.durability == "transient_local" for p in profiles)
    return QosProfile(
        history="keep_last", depth=default_depth,
        reliability="reliable" if reliable else "best_effort",
        durability="transient_local" if transient else "volatile")
