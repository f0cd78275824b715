"""A ``ros2 bag info``-like summary of a bag: files, size, duration, and per topic the type,
message count, mean rate and QoS."""
from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from .reader import Bag, open_bag


@dataclass(frozen=True)
class TopicSummary:
    name: str
    type_name: str
    message_count: int
    rate_hz: float          # (count - 1) / (last - first log time); 0 for fewer than 2 messages
    first_s: float          # [s] log time of the first message
    last_s: float           # [s] log time of the last message
    reliability: str
    durability: str
    serialization_format: str


@dataclass(frozen=True)
class BagInfo:
    path: Path
    files: tuple[Path, ...]
    size_bytes: int
    storage: str
    ros_distro: str
    start_s: float
    end_s: float
    message_count: int
    topics: tuple[TopicSummary, ...]
    recovered: bool
    problems: tuple[str, ...]

    @property
    def duration_s(self) -> float:
        return max(0.0, self.end_s - self.start_s)


def bag_info(path: str | Path | Bag, *, recover: bool = False) -> BagInfo:
    """Summarize a bag (reads every message's log time, decodes none)."""
    bag = path if isinstance(path, Bag) else open_bag(path, recover=recover)
    try:
        first: dict[str, int] = {}
        last: dict[str, int] = {}
        count: dict[str, int] = {}
        for m in bag.messages():
            first.setdefault(m.topic, m.log_time_ns)
            last[m.topic] = m.log_time_ns
            count[m.topic] = count.get(m.topic, 0) + 1
        topics = []
        for name, t in sorted(bag.topics.items()):
            n = count.get(name, 0)
            span_s = (last.get(name, 0) - first.get(name, 0)) / 1e9
            offer = t.qos_profiles[0] if t.qos_profiles else None
            topics.append(TopicSummary(
                name=name, type_name=t.type_name, message_count=n,
                rate_hz=(n - 1) / span_s if n > 1 and span_s > 0 else 0.0,
                first_s=first.get(name, 0) / 1e9, last_s=last.get(name, 0) / 1e9,
                reliability=offer.reliability if offer else "?",
                durability=offer.durability if offer else "?",
                serialization_format=t.serialization_format))
        meta = bag.metadata or {}
        return BagInfo(
            path=bag.path, files=tuple(bag.files), size_bytes=bag.size_bytes,
            storage=meta.get("storage_identifier", "mcap"),
            ros_distro=meta.get("ros_distro", "?"),
            start_s=min(first.values(), default=0) / 1e9,
            end_s=max(last.values(), default=0) / 1e9,
            message_count=sum(count.values()), topics=tuple(topics),
            recovered=bag.recovered, problems=tuple(bag.problems))
    finally:
        if not isinstance(path, Bag):
            bag.close()


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _stamp(t_s: float) -> str:
    """Wall-clock dates for epoch times; plain seconds for simulated time (small values)."""
    if t_s > 1e9:
        return datetime.fromtimestamp(t_s, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f UTC")
    return f"{t_s:.3f} s (simulated time)"


def format_info(info: BagInfo) -> str:
    """The summary as text, laid out like ``ros2 bag info``."""
    width = max((len(t.name) for t in info.topics), default=5)
    twidth = max((len(t.type_name) for t in info.topics), default=4)
    lines = [
        f"Files:             {', '.join(f.name for f in info.files)}",
        f"Bag size:          {_size(info.size_bytes)}",
        f"Storage id:        {info.storage}    ROS distro: {info.ros_distro}",
        f"Duration:          {info.duration_s:.3f} s",
        f"Start:             {_stamp(info.start_s)}",
        f"End:               {_stamp(info.end_s)}",
        f"Messages:          {info.message_count}",
        f"Topics ({len(info.topics)}):",
        f"  {'topic'.ljust(width)}  {'type'.ljust(twidth)}  {'count':>7}  {'rate':>10}  qos",
    ]
    for t in info.topics:
        lines.append(f"  {t.name.ljust(width)}  {t.type_name.ljust(twidth)}  "
                     f"{t.message_count:>7}  {t.rate_hz:>7.2f} Hz  "
                     f"{t.reliability}/{t.durability}")
    if info.recovered:
        lines.append("Recovered read (completed chunks only):")
        lines.extend(f"  {p}" for p in info.problems or ("nothing was lost",))
    return "\n".join(lines)
