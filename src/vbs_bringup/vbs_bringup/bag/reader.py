"""Open rosbag2 MCAP bags (this project's recorder or ``ros2 bag record``) without ROS.

``open_bag(path)`` checks every MCAP file first and refuses a damaged or truncated one with a
:class:`BagDamagedError` that names the file and what is wrong; intact bags are read with
``rosbags`` (AnyReader), which decodes the messages from the schemas stored in the bag.
``open_bag(path, recover=True)`` instead reads every file record by record (the ``mcap``
stream reader) and keeps all completed, CRC-valid chunks of a truncated file: the prefix a
recorder killed with SIGKILL leaves behind.

A *path* is a bag folder (``metadata.yaml`` and ``*.mcap``), a bare ``.mcap`` file, or a run
folder holding exactly one bag folder (``runs/<run name>/``).
"""
from __future__ import annotations

import dataclasses
import heapq
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from .mcap_file import check_mcap_file
from .qos import QosProfile, profiles_from_yaml


class BagError(Exception):
    """A bag could not be opened or read. The message names the path and the reason."""

    def __init__(self, path: Path | str, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = Path(path)
        self.reason = reason


class BagDamagedError(BagError):
    """An MCAP file is truncated or corrupted (open with recover=True to keep what is left)."""


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type_name: str
    message_count: int
    serialization_format: str
    qos_profiles: tuple[QosProfile, ...]
    type_hash: str
    schema_encoding: str
    schema_text: str


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: its serialized CDR bytes and times [ns]."""

    topic: str
    type_name: str
    log_time_ns: int
    data: bytes
    publish_time_ns: int | None = None
    sequence: int = 0


def resolve_bag_path(path: str | Path) -> Path:
    """A bag folder, a .mcap file, or a run folder with exactly one bag folder inside."""
    path = Path(path)
    if not path.exists():
        raise BagError(path, "no such file or folder")
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(path, "not an .mcap file (expected a bag folder or an .mcap file)")
        return path
    if (path / "metadata.yaml").exists() or any(path.glob("*.mcap")):
        return path
    bags = sorted(p for p in path.iterdir() if p.is_dir() and (
        (p / "metadata.yaml").exists() or any(p.glob("*.mcap"))))
    if len(bags) == 1:
        return bags[0]
    if not bags:
        raise BagError(path, "no bag here: neither metadata.yaml nor *.mcap in it or in a "
                       "subfolder")
    raise BagError(path, f"{len(bags)} bags in this folder ({', '.join(b.name for b in bags)}): "
                   "name one")


def _bag_files(bag: Path) -> tuple[list[Path], dict | None]:
    """The MCAP files of a bag and its parsed metadata.yaml (None if there is none)."""
    if bag.is_file():
        return [bag], None
    meta_path = bag / "metadata.yaml"
    present = sorted(bag.glob("*.mcap"), key=_split_index)
    if not meta_path.exists():
        return present, None
    try:
        info = yaml.safe_load(meta_path.read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagDamagedError(meta_path, f"unreadable rosbag2 metadata: {exc}") from None
    listed = [bag / p for p in info.get("relative_file_paths", [])]
    missing = [p.name for p in listed if not p.exists()]
    if missing:
        raise BagDamagedError(bag, f"metadata.yaml lists {', '.join(missing)}, which is missing")
    return listed, info


def _split_index(path: Path) -> tuple[int, str]:
    stem = path.stem
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else 0, stem)


class Bag:
    """An opened bag: topics, raw and decoded messages, tables. Use as a context manager."""

    def __init__(self, path: str | Path, *, recover: bool = False):
        self.path = resolve_bag_path(path)
        self.recovered = recover
        self.problems: list[str] = []   # what recover=True had to skip
        files, self.metadata = _bag_files(self.path)
        unlisted = []
        if self.metadata is not None and self.path.is_dir():
            unlisted = [p for p in sorted(self.path.glob("*.mcap")) if p not in files]
        if not files:
            raise BagError(self.path, "the bag folder holds no .mcap file")
        if not recover:
            if self.metadata is None and self.path.is_dir():
                raise BagDamagedError(self.path, "no metadata.yaml: the recorder did not close "
                                      "the bag (open with recover=True to read what was written)")
            if unlisted:
                raise BagDamagedError(unlisted[0], "not listed in metadata.yaml (a split file "
                                      "of a recorder that did not close); use recover=True")
            for f in files:
                problem = check_mcap_file(f)
                if problem:
                    raise BagDamagedError(f, f"{problem}; open with recover=True to read the "
                                          "completed chunks")
        self.files = files + unlisted
        self._reader: AnyReader | None = None
        self._recovered: _Recovered | None = None
        if recover:
            self._recovered = _Recovered(self.files, self.problems)
            self._typestore = self._recovered.typestore
        else:
            self._reader = AnyReader([self.path])
            try:
                self._reader.open()
            except AnyReaderError as exc:
                raise BagDamagedError(self.path, f"rosbags cannot open it: {exc}") from None
            self._typestore = self._reader.typestore
        self.topics = self._topic_infos()

    # -- information -------------------------------------------------------------------------
    def _topic_infos(self) -> dict[str, TopicInfo]:
        if self._recovered is not None:
            return dict(self._recovered.topics)
        assert self._reader is not None
        counts: dict[str, int] = {}
        infos: dict[str, TopicInfo] = {}
        for c in self._reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            ext = c.ext
            qos = tuple(QosProfile.from_dict(_rosbags_qos_dict(q))
                        for q in getattr(ext, "offered_qos_profiles", []) or [])
            infos[c.topic] = TopicInfo(
                name=c.topic, type_name=c.msgtype, message_count=counts[c.topic],
                serialization_format=getattr(ext, "serialization_format", "cdr"),
                qos_profiles=qos, type_hash=c.digest or "",
                schema_encoding="ros2msg" if c.msgdef.format.name == "MSG" else "ros2idl",
                schema_text=c.msgdef.data)
        return infos

    @property
    def start_ns(self) -> int:
        if self._recovered is not None:
            return self._recovered.start_ns
        assert self._reader is not None
        return self._reader.start_time

    @property
    def end_ns(self) -> int:
        if self._recovered is not None:
            return self._recovered.end_ns
        assert self._reader is not None
        # rosbags reports an exclusive end (last log time + 1 ns)
        return self._reader.end_time - 1 if self._reader.message_count else self.start_ns

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def size_bytes(self) -> int:
        return sum(f.stat().st_size for f in self.files)

    # -- messages ----------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (raw CDR), optionally only of some topics."""
        wanted = set(topics) if topics is not None else None
        if wanted is not None and (unknown := wanted - set(self.topics)):
            raise BagError(self.path, f"no topic {', '.join(sorted(unknown))} in the bag "
                           f"(it has {', '.join(sorted(self.topics))})")
        if self._recovered is not None:
            yield from self._recovered.messages(wanted)
            return
        assert self._reader is not None
        conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        try:
            for c, t_ns, raw in self._reader.messages(connections=conns):
                yield BagMessage(c.topic, c.msgtype, t_ns, bytes(raw))
        except Exception as exc:  # rosbags raises its own errors on corrupt chunks
            raise BagDamagedError(self.path, f"reading messages failed: {exc}") from None

    def decode(self, message: BagMessage) -> object:
        """The message as a rosbags dataclass (fields as in the .msg)."""
        try:
            return self._typestore.deserialize_cdr(message.data, message.type_name)
        except Exception as exc:
            raise BagError(self.path, f"cannot decode a {message.type_name} on "
                           f"{message.topic} at {message.log_time_ns} ns: {exc}") from None

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, object]]:
        """(raw message, decoded message) pairs in log-time order."""
        for m in self.messages(topics):
            yield m, self.decode(m)

    def dataframe(self, topic: str) -> pd.DataFrame:
        """A topic as a table: one row per message, one column per (nested) field.

        Columns ``log_time_ns`` and ``t_s`` (log time [s]) come first; nested fields are
        flattened with dots (``header.stamp.sec``); ``stamp_s`` is added when the message has
        a ``header``. Arrays and sequences of messages stay in one object column.
        """
        rows = []
        for m, msg in self.decoded([topic]):
            row = {"log_time_ns": m.log_time_ns, "t_s": m.log_time_ns / 1e9}
            _flatten(msg, "", row)
            if "header.stamp.sec" in row:
                row["stamp_s"] = row["header.stamp.sec"] + row["header.stamp.nanosec"] * 1e-9
            rows.append(row)
        return pd.DataFrame(rows)

    def dataframes(self, topics: Iterable[str] | None = None) -> dict[str, pd.DataFrame]:
        return {t: self.dataframe(t) for t in (topics or sorted(self.topics))}

    # -- lifetime ----------------------------------------------------------------------------
    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_bag(path: str | Path, *, recover: bool = False) -> Bag:
    """Open a bag; refuse a damaged one unless recover=True (see the module doc)."""
    return Bag(path, recover=recover)


def _flatten(value: object, prefix: str, row: dict) -> None:
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            if f.name.startswith("__"):
                continue
            _flatten(getattr(value, f.name), f"{prefix}{f.name}.", row)
    elif isinstance(value, np.ndarray):
        row[prefix[:-1]] = value.copy()
    else:
        row[prefix[:-1]] = value


def _rosbags_qos_dict(q) -> dict:
    return {"history": q.history.name.lower(), "depth": q.depth,
            "reliability": q.reliability.name.lower(), "durability": q.durability.name.lower(),
            "deadline": {"sec": q.deadline.sec, "nsec": q.deadline.nsec},
            "lifespan": {"sec": q.lifespan.sec, "nsec": q.lifespan.nsec},
            "liveliness": q.liveliness.name.lower(),
            "liveliness_lease_duration": {"sec": q.liveliness_lease_duration.sec,
                                          "nsec": q.liveliness_lease_duration.nsec},
            "avoid_ros_namespace_conventions": q.avoid_ros_namespace_conventions}


class _Recovered:
    """Everything readable in possibly truncated MCAP files, read record by record."""

    def __init__(self, files: list[Path], problems: list[str]):
        self.schemas: dict[tuple[int, int], Schema] = {}
        self.channels: dict[tuple[int, int], Channel] = {}
        self.per_file: list[list[tuple[int, int, Message]]] = []
        for index, path in enumerate(files):
            msgs: list[tuple[int, int, Message]] = []
            self._read_file(index, path, msgs, problems)
            msgs.sort(key=lambda x: (x[0], x[1]))  # log time, then file order
            self.per_file.append(msgs)
        self.typestore = get_typestore(Stores.EMPTY)
        types: dict = {}
        for schema in {s.name: s for s in self.schemas.values()}.values():
            text = schema.data.decode()
            if schema.encoding == "ros2msg":
                types.update(get_types_from_msg(text, schema.name))
            elif schema.encoding == "ros2idl":
                for part in text.split("=" * 80 + "\n")[1:]:
                    types.update(get_types_from_idl(part.split("\n", 1)[1]))
        self.typestore.register(types)
        counts: dict[str, int] = {}
        for msgs in self.per_file:
            for _, _, m in msgs:
                topic = self._channel(m).topic
                counts[topic] = counts.get(topic, 0) + 1
        self.topics: dict[str, TopicInfo] = {}
        for (fi, _), ch in self.channels.items():
            if ch.topic in self.topics:
                continue
            schema = self.schemas.get((fi, ch.schema_id))
            self.topics[ch.topic] = TopicInfo(
                name=ch.topic, type_name=schema.name if schema else "",
                message_count=counts.get(ch.topic, 0), serialization_format=ch.message_encoding,
                qos_profiles=tuple(profiles_from_yaml(ch.metadata.get("offered_qos_profiles"))),
                type_hash=ch.metadata.get("topic_type_hash", ""),
                schema_encoding=schema.encoding if schema else "",
                schema_text=schema.data.decode() if schema else "")
        times = [m.log_time for msgs in self.per_file for _, _, m in msgs]
        self.start_ns = min(times) if times else 0
        self.end_ns = max(times) if times else 0

    def _channel(self, m: Message) -> Channel:
        return self.channels[(m.file_index, m.channel_id)]  # type: ignore[attr-defined]

    def _read_file(self, index: int, path: Path, msgs: list, problems: list[str]) -> None:
        order = 0
        with open(path, "rb") as stream:
            reader = StreamReader(stream, skip_magic=False, emit_chunks=True, validate_crcs=True)
            try:
                for record in reader.records:
                    if isinstance(record, Chunk):
                        try:
                            inner = breakup_chunk(record, validate_crc=True)
                        except Exception as exc:
                            problems.append(f"{path.name}: skipped a chunk that fails its "
                                            f"CRC/decompression: {exc}")
                            continue
                    else:
                        inner = [record]
                    for r in inner:
                        if isinstance(r, Schema):
                            self.schemas[(index, r.id)] = r
                        elif isinstance(r, Channel):
                            self.channels[(index, r.id)] = r
                        elif isinstance(r, Message):
                            r.file_index = index  # type: ignore[attr-defined]
                            msgs.append((r.log_time, order, r))
                            order += 1
                    if isinstance(record, Footer):
                        break
            except (McapError, EOFError, ValueError) as exc:
                problems.append(f"{path.name}: stopped at byte {stream.tell()} of "
                                f"{path.stat().st_size}: {type(exc).__name__} {exc}".rstrip())

    def messages(self, wanted: set[str] | None) -> Iterator[BagMessage]:
        streams = [((t, o, m) for t, o, m in msgs) for msgs in self.per_file]
        for _, _, m in heapq.merge(*streams, key=lambda x: (x[0], x[1])):
            ch = self._channel(m)
            if wanted is not None and ch.topic not in wanted:
                continue
            schema = self.schemas.get((m.file_index, ch.schema_id))  # type: ignore[attr-defined]
            yield BagMessage(ch.topic, schema.name if schema else "", m.log_time, bytes(m.data),
                             m.publish_time, m.sequence)
