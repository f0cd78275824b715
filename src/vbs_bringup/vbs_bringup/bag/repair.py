"""Repair what a killed recorder left, so that every reader opens the bag as one sequence.

A recorder killed with SIGKILL leaves its open ``.mcap`` file without summary and footer (the
readers refuse it) and no ``metadata.yaml`` that lists it. ``repair_mcap(file)`` rewrites such
a file as a complete MCAP file from everything it still holds (schemas, channels, the
messages of every complete, CRC-valid chunk, metadata records), in the original order, and
``vbs_bringup.bag.writer.repair_bag(folder)`` does so for every damaged file of a bag and
writes a ``metadata.yaml`` listing all its files (rosbag2 version 9, as the writer does): then ``rosbags`` (AnyReader on
the folder) and ``mcap`` / ``mcap-ros2-support`` (file by file, in the listed order) read the
whole bag, up to the last chunk the killed writer completed.

``scan_bag(folder)`` is what a resuming writer needs (the files, their time ranges and
message counts, and each topic with its type, definition, hash and QoS): the recorder
respawned by the launcher continues the bag in the next split file. No ROS here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from .mcap_file import check_mcap_file
from .qos import QosProfile, profiles_from_yaml
from .schema import MessageDefinition

REPAIR_CHUNK_BYTES = 64 * 1024


@dataclass
class RepairReport:
    """What ``repair_mcap`` did to one file."""
    path: Path
    repaired: bool                      # False: the file was intact, nothing done
    messages: int = 0                   # messages kept
    problem: str = ""                   # why it needed repair
    stopped: str = ""                   # where reading the damaged tail stopped

    def describe(self) -> str:
        if not self.repaired:
            return f"{self.path.name}: intact"
        return (f"{self.path.name}: repaired ({self.problem}); kept {self.messages} messages"
                + (f"; {self.stopped}" if self.stopped else ""))


@dataclass
class FileSummary:
    """One complete MCAP file of a bag."""
    path: Path
    start_ns: int
    end_ns: int
    message_count: int


@dataclass
class TopicSummary:
    """One topic over the files of a bag."""
    name: str
    type_name: str
    definition: MessageDefinition
    type_hash: str
    qos_profiles: tuple[QosProfile, ...]
    serialization_format: str
    message_count: int = 0


@dataclass
class BagScan:
    files: list[FileSummary] = field(default_factory=list)
    topics: dict[str, TopicSummary] = field(default_factory=dict)
    repairs: list[RepairReport] = field(default_factory=list)

    @property
    def next_index(self) -> int:
        return max((split_index(f.path) for f in self.files), default=-1) + 1


def split_index(path: Path) -> int:
    tail = path.stem.rsplit("_", 1)[-1]
    return int(tail) if tail.isdigit() else 0


def repair_mcap(path: str | Path) -> RepairReport:
    """Rewrite a truncated/damaged MCAP file as a complete one (see the module doc)."""
    path = Path(path)
    problem = check_mcap_file(path)
    if problem is None:
        return RepairReport(path, repaired=False)
    report = RepairReport(path, repaired=True, problem=problem.split(" (")[0])
    tmp = path.with_name(path.name + ".repair")
    with open(path, "rb") as src, open(tmp, "wb") as dst:
        writer: McapWriter | None = None
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}

        def start(header: Header | None) -> McapWriter:
            w = McapWriter(dst, chunk_size=REPAIR_CHUNK_BYTES,
                           compression=CompressionType.NONE)
            w.start(profile=header.profile if header else "ros2",
                    library=(header.library if header else "") + " (repaired)")
            return w

        def write(record) -> None:
            nonlocal writer
            if writer is None:
                writer = start(None)
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding,
                                                               record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding,
                    schema_ids.get(record.schema_id, 0), dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(channel_ids[record.channel_id], record.log_time,
                                   record.data, record.publish_time, record.sequence)
                report.messages += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))

        reader = StreamReader(src, skip_magic=False, emit_chunks=True, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Header):
                    writer = start(record)
                    continue
                if isinstance(record, Footer):
                    break
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception as exc:   # a chunk torn by the kill: skip it
                        report.stopped = f"skipped a chunk failing its CRC: {exc}"
                        continue
                else:
                    inner = [record]
                for r in inner:
                    write(r)
        except (McapError, EOFError, ValueError) as exc:
            report.stopped = (f"read up to byte {src.tell()} of {path.stat().st_size} "
                              f"({type(exc).__name__})")
        if writer is None:
            writer = start(None)
        writer.finish()
    tmp.replace(path)
    return report


def summarize_mcap(path: Path) -> tuple[FileSummary, list[tuple[Schema, Channel, int]]]:
    """A complete file's time range and counts, and (schema, channel, count) per channel."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise McapError(f"{path.name}: no summary statistics")
    st = summary.statistics
    channels = [(summary.schemas.get(ch.schema_id), ch,
                 st.channel_message_counts.get(ch.id, 0)) for ch in summary.channels.values()]
    count = st.message_count
    return FileSummary(path, st.message_start_time if count else 0,
                       st.message_end_time if count else 0, count), channels


def scan_bag(bag_dir: str | Path, *, repair: bool = True) -> BagScan:
    """The files and topics of a bag folder (damaged files repaired first when ``repair``)."""
    bag_dir = Path(bag_dir)
    scan = BagScan()
    for path in sorted(bag_dir.glob("*.mcap"), key=split_index):
        if repair:
            report = repair_mcap(path)
            if report.repaired:
                scan.repairs.append(report)
        info, channels = summarize_mcap(path)
        scan.files.append(info)
        for schema, ch, count in channels:
            topic = scan.topics.get(ch.topic)
            if topic is None:
                type_name = schema.name if schema else ""
                topic = scan.topics[ch.topic] = TopicSummary(
                    name=ch.topic, type_name=type_name,
                    definition=MessageDefinition(type_name, schema.encoding if schema else "",
                                                 schema.data.decode() if schema else ""),
                    type_hash=ch.metadata.get("topic_type_hash", ""),
                    qos_profiles=tuple(profiles_from_yaml(
                        ch.metadata.get("offered_qos_profiles"))),
                    serialization_format=ch.message_encoding)
            topic.message_count += count
    return scan


def bag_is_complete(bag_dir: str | Path) -> bool:
    """Every .mcap file of the folder is complete and listed in its metadata.yaml."""
    bag_dir = Path(bag_dir)
    meta = bag_dir / "metadata.yaml"
    files = sorted(bag_dir.glob("*.mcap"))
    if not meta.exists():
        return not files
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        listed = set(info.get("relative_file_paths") or [])
    except (yaml.YAMLError, KeyError, TypeError):
        return False
    return ({f.name for f in files} == listed
            and all(check_mcap_file(f) is None for f in files))
