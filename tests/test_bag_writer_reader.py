"""BagWriter output read back by rosbags, by the mcap library, and by our reader, including
truncated files (vbs_bringup.bag.writer / reader / info)."""
import shutil

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from vbs_bringup.bag.info import bag_info, format_info
from vbs_bringup.bag.qos import QosProfile, profiles_from_yaml
from vbs_bringup.bag.reader import BagDamagedError, BagError, open_bag
from vbs_bringup.bag.writer import BagWriteError, BagWriter, WriterOptions

STORE = get_typestore(Stores.ROS2_JAZZY)
Float64 = STORE.types["std_msgs/msg/Float64"]
FluidPressure = STORE.types["sensor_msgs/msg/FluidPressure"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]
N = 2000
T0_NS = 1_000_000_000
DT_NS = 10_000_000  # 100 Hz


def _pressure(i: int) -> bytes:
    msg = FluidPressure(Header(Time(i, 0), f"frame{i}"), 1e5 + i, 0.5)
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/FluidPressure"))


def _setpoint(i: int) -> bytes:
    return bytes(STORE.serialize_cdr(Float64(0.5 * i), "std_msgs/msg/Float64"))


RELIABLE_LATCHED = QosProfile(history="unknown", depth=0, durability="transient_local")


def _write_bag(path, options=None, count=N, close=True):
    w = BagWriter(path, options or WriterOptions(flush_period_s=0))
    w.add_topic("/vbs/pressure", "sensor_msgs/msg/FluidPressure",
                qos_profiles=[RELIABLE_LATCHED])
    w.add_topic("/vbs/depth_setpoint", "std_msgs/Float64")
    for i in range(count):
        w.write("/vbs/pressure", _pressure(i), T0_NS + i * DT_NS, sequence=i + 1)
        w.write("/vbs/depth_setpoint", _setpoint(i), T0_NS + i * DT_NS + 1)
    if close:
        w.close()
    return w


@pytest.fixture(scope="module")
def bag_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run1"
    _write_bag(path)
    return path


def test_rosbags_reads_every_message_in_order(bag_dir):
    with AnyReader([bag_dir]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {"/vbs/pressure": N, "/vbs/depth_setpoint": N}
        values = [(c.topic, t, reader.deserialize(raw, c.msgtype))
                  for c, t, raw in reader.messages()]
    pressures = [m.fluid_pressure for topic, _, m in values if topic == "/vbs/pressure"]
    assert pressures == [1e5 + i for i in range(N)]
    times = [t for _, t, _ in values]
    assert times == sorted(times) and times[0] == T0_NS


def test_mcap_file_has_rosbag2_profile_schemas_channels_and_metadata(bag_dir):
    with open(bag_dir / "run1_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    schemas = {s.name: s for s in summary.schemas.values()}
    assert schemas["sensor_msgs/msg/FluidPressure"].encoding == "ros2msg"
    assert b"MSG: std_msgs/Header" in schemas["sensor_msgs/msg/FluidPressure"].data
    channel = next(c for c in summary.channels.values() if c.topic == "/vbs/pressure")
    assert channel.message_encoding == "cdr"
    assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    assert profiles_from_yaml(channel.metadata["offered_qos_profiles"]) == [RELIABLE_LATCHED]
    assert summary.statistics.message_count == 2 * N
    assert summary.statistics.chunk_count > 1  # small chunks (64 KiB default)
    inner = yaml.safe_load(metadata["rosbag2"]["serialized_metadata"])
    assert inner["version"] == 9 and inner["message_count"] == 2 * N


def test_metadata_yaml_is_rosbag2_version_9(bag_dir):
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["message_count"] == 2 * N
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0_NS
    assert info["duration"]["nanoseconds"] == (N - 1) * DT_NS + 1
    topic = next(t for t in info["topics_with_message_count"]
                 if t["topic_metadata"]["name"] == "/vbs/pressure")
    assert topic["message_count"] == N
    qos = topic["topic_metadata"]["offered_qos_profiles"][0]
    assert qos["durability"] == "transient_local" and qos["history"] == "unknown"
    assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE


def test_mcap_ros2_support_decodes_every_message(bag_dir):
    decoder = pytest.importorskip("mcap_ros2.decoder")
    with open(bag_dir / "run1_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        decoded = [(ch.topic, msg) for _, ch, _, msg in reader.iter_decoded_messages()]
    assert len(decoded) == 2 * N
    last = [m for t, m in decoded if t == "/vbs/pressure"][-1]
    assert last.header.frame_id == f"frame{N - 1}" and last.fluid_pressure == 1e5 + N - 1


def test_our_reader_gives_tables_and_info(bag_dir):
    with open_bag(bag_dir) as bag:
        df = bag.dataframe("/vbs/pressure")
        assert list(df["fluid_pressure"]) == [1e5 + i for i in range(N)]
        assert list(df["stamp_s"][:3]) == [0.0, 1.0, 2.0]
        assert bag.topics["/vbs/pressure"].qos_profiles == (RELIABLE_LATCHED,)
        with pytest.raises(BagError, match="no topic /nope"):
            list(bag.messages(["/nope"]))
    info = bag_info(bag_dir)
    rates = {t.name: t.rate_hz for t in info.topics}
    assert rates["/vbs/pressure"] == pytest.approx(100.0, rel=1e-9)  # exact 10 ms spacing
    assert info.duration_s == pytest.approx((N - 1) * DT_NS / 1e9, abs=2e-9)
    assert "/vbs/depth_setpoint" in format_info(info)


def test_run_folder_with_one_bag_resolves_to_it(bag_dir):
    with open_bag(bag_dir.parent) as bag:
        assert bag.path == bag_dir


def test_split_bag_lists_every_file_and_keeps_all_messages(tmp_path):
    path = tmp_path / "split"
    w = _write_bag(path, WriterOptions(flush_period_s=0, chunk_size_bytes=4096,
                                       max_file_size_bytes=20_000))
    assert len(w.files) > 3
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == [f.name for f in w.files]
    assert sum(f["message_count"] for f in info["files"]) == 2 * N
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == 2 * N


def test_truncated_file_is_refused_with_the_file_and_the_reason(bag_dir, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = (bag_dir / "run1_0.mcap").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagDamagedError, match=r"cut\.mcap.*truncated.*recover=True"):
        open_bag(cut)


def test_truncated_file_recovers_a_prefix_of_the_messages(bag_dir, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = (bag_dir / "run1_0.mcap").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with open_bag(bag_dir) as full:
        original = [(m.topic, m.log_time_ns, m.data) for m in full.messages()]
    with open_bag(cut, recover=True) as bag:
        recovered = [(m.topic, m.log_time_ns, m.data) for m in bag.messages()]
        assert bag.problems and "cut.mcap" in bag.problems[0]
        df = bag.dataframe("/vbs/pressure")
    # half the file holds about half the messages; only whole chunks (<= 64 KiB) are lost
    assert 0.3 * len(original) < len(recovered) < 0.6 * len(original)
    assert recovered == original[: len(recovered)]
    assert list(df["fluid_pressure"]) == [1e5 + i for i in range(len(df))]


def test_flushed_chunks_survive_a_writer_that_never_closes(tmp_path):
    # what SIGKILL leaves: no summary, no metadata.yaml, but every flushed chunk is readable
    path = tmp_path / "killed"
    w = _write_bag(path, count=500, close=False)
    w.flush()
    w._file.stream.flush()
    with pytest.raises(BagDamagedError, match="no metadata.yaml"):
        open_bag(path)
    with open_bag(path, recover=True) as bag:
        assert {k: t.message_count for k, t in bag.topics.items()} == {
            "/vbs/pressure": 500, "/vbs/depth_setpoint": 500}
    w.close()


def test_writer_refuses_a_non_empty_folder_and_unknown_topics(bag_dir, tmp_path):
    with pytest.raises(BagWriteError, match="not empty"):
        BagWriter(bag_dir)
    w = BagWriter(tmp_path / "new")
    with pytest.raises(BagWriteError, match="/nope was not added"):
        w.write("/nope", b"", 0)
    w.close()
    with pytest.raises(ValueError, match="compression"):
        WriterOptions(compression="gzip")


def test_garbage_file_is_not_an_mcap(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello" * 100)
    with pytest.raises(BagDamagedError, match="not an MCAP file"):
        open_bag(bad)
    shutil.rmtree(tmp_path)
