"""A rosbag2-compatible MCAP bag writer (what ``ros2 bag record -s mcap`` writes), no rclpy.

A bag is a folder ``<name>/`` holding ``<name>_0.mcap`` (``_1``, ``_2`` ... after a split)
and a ``metadata.yaml`` (rosbag2 metadata version 9) written on close. Each MCAP file has
profile ``ros2``, one schema per type (``pkg/msg/Type``, encoding ``ros2msg``, the full
definition text of :mod:`.schema`), one channel per topic (message encoding ``cdr``, metadata
``offered_qos_profiles`` YAML and ``topic_type_hash``), and a ``rosbag2`` metadata record
with the serialized bag metadata, like rosbag2's MCAP storage plugin.

Chunks are kept small and closed at least every ``flush_period_s`` so that a writer killed
hard (SIGKILL, power loss) leaves every completed chunk recoverable by the reader.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import BinaryIO

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from vbs_sim.parameters import check_fields, param

from .qos import QosProfile, profiles_to_yaml
from .schema import MessageDefinition, message_definition, normalize_type_name, type_hash

METADATA_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
PROFILE = "ros2"
_COMPRESSION = {"": CompressionType.NONE, "none": CompressionType.NONE,
                "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}


class BagWriteError(RuntimeError):
    """The bag could not be created or written."""


def _library_name() -> str:
    try:
        return f"vbs_bringup {version('vbs_bringup')}; mcap {version('mcap')}"
    except PackageNotFoundError:
        return "vbs_bringup"


@dataclass(frozen=True)
class WriterOptions:
    """How the bag is written. Sizes in bytes, times in seconds."""

    chunk_size_bytes: int = param(64 * 1024, "bytes", 0, lo_open=True,
                                  doc="MCAP chunk size (rosbag2: 768 KiB): a killed recorder "
                                      "loses at most one chunk")
    flush_period_s: float = param(1.0, "s, wall", 0.0,
                                  doc="close the open chunk at least this often; 0 = by size "
                                      "only")
    max_file_size_bytes: int = param(0, "bytes", 0,
                                     doc="split into a new .mcap beyond this; 0 = never")
    compression: str = param("", choices=tuple(_COMPRESSION), doc="chunk compression")
    ros_distro: str = "jazzy"
    custom_data: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass
class TopicRecord:
    """A topic registered in the bag and its statistics."""

    name: str
    type_name: str
    definition: MessageDefinition
    type_hash: str
    qos_profiles: tuple[QosProfile, ...]
    serialization_format: str = "cdr"
    message_count: int = 0


@dataclass
class _FileRecord:
    path: Path
    stream: BinaryIO
    mcap: McapWriter
    channel_ids: dict[str, int]
    start_ns: int | None = None
    end_ns: int | None = None
    message_count: int = 0


class BagWriter:
    """Write CDR messages to a rosbag2 MCAP bag folder. Use as a context manager.

    >>> with BagWriter("runs/demo/bag") as bag:
    ...     bag.add_topic("/vbs/depth_setpoint", "std_msgs/msg/Float64")
    ...     bag.write("/vbs/depth_setpoint", cdr_bytes, log_time_ns=t_ns)
    """

    def __init__(self, bag_dir: str | Path, options: WriterOptions | None = None):
        self.path = Path(bag_dir)
        self.options = options or WriterOptions()
        if self.path.exists() and any(self.path.iterdir()):
            raise BagWriteError(f"bag folder {self.path} exists and is not empty: "
                                "choose a new output folder")
        self.path.mkdir(parents=True, exist_ok=True)
        self.topics: dict[str, TopicRecord] = {}
        self._schema_names: list[str] = []
        self._closed_files: list[dict] = []
        self._file: _FileRecord | None = None
        self._file_index = 0
        self._lock = threading.Lock()
        self._last_flush = time.monotonic()
        self._closed = False
        self._open_file()

    # -- public API -------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, *,
                  qos_profiles: Sequence[QosProfile] = (),
                  definition: MessageDefinition | None = None,
                  rihs01: str | None = None,
                  serialization_format: str = "cdr") -> TopicRecord:
        """Register a topic (once). Definition and hash default to the installed ones."""
        type_name = normalize_type_name(type_name)
        with self._lock:
            self._check_open()
            if name in self.topics:
                existing = self.topics[name]
                if existing.type_name != type_name:
                    raise BagWriteError(f"topic {name} is already in the bag with type "
                                        f"{existing.type_name}, not {type_name}")
                return existing
            record = TopicRecord(
                name=name, type_name=type_name,
                definition=definition or message_definition(type_name),
                type_hash=rihs01 if rihs01 is not None else type_hash(type_name),
                qos_profiles=tuple(qos_profiles), serialization_format=serialization_format)
            self.topics[name] = record
            self._register(record)
            return record

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Append one serialized message. Times in ns on the recording clock."""
        with self._lock:
            self._check_open()
            record = self.topics.get(topic)
            if record is None:
                raise BagWriteError(f"topic {topic} was not added to the bag {self.path} "
                                    "(call add_topic first)")
            f = self._file
            assert f is not None
            f.mcap.add_message(
                channel_id=f.channel_ids[topic], log_time=log_time_ns, data=data,
                publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                sequence=sequence & 0xFFFFFFFF)
            record.message_count += 1
            f.message_count += 1
            f.start_ns = log_time_ns if f.start_ns is None else min(f.start_ns, log_time_ns)
            f.end_ns = log_time_ns if f.end_ns is None else max(f.end_ns, log_time_ns)
            self._flush_if_due_locked()
            limit = self.options.max_file_size_bytes
            if limit and f.stream.tell() >= limit:
                self._split_locked()

    def flush_if_due(self) -> None:
        """Close the open chunk if flush_period_s has passed since the last one."""
        with self._lock:
            if not self._closed:
                self._flush_if_due_locked()

    def flush(self) -> None:
        """Close the open chunk and push it to the file now."""
        with self._lock:
            if not self._closed:
                self._flush_locked()

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def files(self) -> list[Path]:
        done = [self.path / f["path"] for f in self._closed_files]
        return done + ([self._file.path] if self._file else [])

    def close(self) -> None:
        """Finish the MCAP file(s) (summary, indexes, rosbag2 record) and write metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._close_file_locked()
            self._closed = True
            self._write_metadata_yaml()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise BagWriteError(f"bag {self.path} is closed")

    def _open_file(self) -> None:
        path = self.path / f"{self.path.name}_{self._file_index}.mcap"
        stream = open(path, "xb")  # closed in _close_file_locked
        writer = McapWriter(stream, chunk_size=self.options.chunk_size_bytes,
                            compression=_COMPRESSION[self.options.compression])
        writer.start(profile=PROFILE, library=_library_name())
        self._file = _FileRecord(path=path, stream=stream, mcap=writer, channel_ids={})
        self._schema_ids: dict[str, int] = {}
        for record in self.topics.values():
            self._register(record)

    def _register(self, record: TopicRecord) -> None:
        f = self._file
        assert f is not None
        schema_id = self._schema_ids.get(record.type_name)
        if schema_id is None:
            schema_id = f.mcap.register_schema(
                name=record.type_name, encoding=record.definition.encoding,
                data=record.definition.text.encode())
            self._schema_ids[record.type_name] = schema_id
        f.channel_ids[record.name] = f.mcap.register_channel(
            topic=record.name, message_encoding=record.serialization_format,
            schema_id=schema_id,
            metadata={"offered_qos_profiles": profiles_to_yaml(record.qos_profiles),
                      "topic_type_hash": record.type_hash})

    def _flush_if_due_locked(self) -> None:
        period = self.options.flush_period_s
        if period and time.monotonic() - self._last_flush >= period:
            self._flush_locked()

    def _flush_locked(self) -> None:
        if self._file is not None:
            self._file.mcap.flush()
        self._last_flush = time.monotonic()

    def _split_locked(self) -> None:
        self._close_file_locked()
        self._file_index += 1
        self._open_file()
        self._write_metadata_yaml()  # so a later crash still lists the completed files

    def _close_file_locked(self) -> None:
        f = self._file
        if f is None:
            return
        self._closed_files.append(self._file_info(f))
        metadata = self._metadata()
        f.mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            metadata, sort_keys=False, default_flow_style=False)})
        f.mcap.finish()
        f.stream.close()
        self._file = None

    def _file_info(self, f: _FileRecord) -> dict:
        start = f.start_ns or 0
        return {"path": f.path.name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": (f.end_ns or start) - start},
                "message_count": f.message_count}

    def _metadata(self) -> dict:
        """The rosbag2 BagMetadata mapping (version 9), keys in rosbag2's order."""
        starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in self._closed_files
                  if f["message_count"]]
        ends = [f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
                for f in self._closed_files if f["message_count"]]
        start = min(starts) if starts else 0
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_IDENTIFIER,
            "duration": {"nanoseconds": (max(ends) - start) if ends else 0},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["message_count"] for f in self._closed_files),
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": t.name, "type": t.type_name,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": [q.to_dict() for q in t.qos_profiles],
                    "type_description_hash": t.type_hash},
                 "message_count": t.message_count}
                for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f["path"] for f in self._closed_files],
            "files": list(self._closed_files),
            "custom_data": dict(self.options.custom_data) or None,
            "ros_distro": self.options.ros_distro,
        }

    def _write_metadata_yaml(self) -> None:
        text = yaml.safe_dump({"rosbag2_bagfile_information": self._metadata()},
                              sort_keys=False, default_flow_style=False)
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text)
        tmp.replace(self.path / "metadata.yaml")
