"""What a killed recorder leaves is repaired so every reader opens the bag as one sequence
(issue 10, vbs_bringup.bag.repair): a file cut anywhere is rewritten as a complete MCAP file
holding the messages of every complete chunk, a resumed writer continues in the next split
file with the counts carried over, and rosbags, open_bag and mcap-ros2-support read it all."""
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from vbs_bringup.bag.reader import BagDamagedError, check_mcap_file, open_bag
from vbs_bringup.bag.repair import bag_is_complete, repair_mcap
from vbs_bringup.bag.writer import BagWriter, WriterOptions, repair_bag

STORE = get_typestore(Stores.ROS2_JAZZY)
Float64 = STORE.types["std_msgs/msg/Float64"]
N = 3000
DT_NS = 10_000_000


def _data(i: int) -> bytes:
    return bytes(STORE.serialize_cdr(Float64(float(i)), "std_msgs/msg/Float64"))


def _killed_writer(path, start=0, count=N, chunk=4096):
    """A writer that stops mid-stream without closing (the bytes of a SIGKILL)."""
    w = BagWriter(path, WriterOptions(chunk_size_bytes=chunk, flush_period_s=0),
                  resume=start > 0)
    w.add_topic("/vbs/depth_setpoint", "std_msgs/msg/Float64")
    for i in range(start, start + count):
        w.write("/vbs/depth_setpoint", _data(i), (i + 1) * DT_NS)
    w._file.stream.flush()        # what the OS has when the process dies
    return w


def _values_mcap_ros2(path):
    with open(path, "rb") as f:
        return [int(m.data) for _, _, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]


@pytest.mark.parametrize("cut", [0.3, 0.77, 1.0])
def test_a_file_cut_anywhere_is_repaired_to_its_complete_chunks(tmp_path, cut):
    bag = tmp_path / "bag"
    _killed_writer(bag)
    f = bag / "bag_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[:int(len(data) * cut)])
    assert "no MCAP footer" in check_mcap_file(f)
    report = repair_mcap(f)
    assert report.repaired and check_mcap_file(f) is None
    values = _values_mcap_ros2(f)
    # a prefix of the stream, in order: at most the chunks after the cut are lost
    assert values == list(range(len(values)))
    assert len(values) >= int(N * cut) - 200, (len(values), report.describe())
    assert not repair_mcap(f).repaired, "an intact file is left alone"


def test_a_resumed_writer_continues_the_bag_in_the_next_split_file(tmp_path):
    bag = tmp_path / "bag"
    _killed_writer(bag, count=1000)
    with pytest.raises(BagDamagedError):
        open_bag(bag).close()
    assert not bag_is_complete(bag)
    w = _killed_writer(bag, start=1000, count=500)
    assert [r.path.name for r in w.repairs] == ["bag_0.mcap"]
    w.close()
    assert bag_is_complete(bag)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == ["bag_0.mcap", "bag_1.mcap"]
    first, second = (_values_mcap_ros2(bag / n) for n in meta["relative_file_paths"])
    assert second == list(range(1000, 1500)) and first == list(range(len(first)))
    total = len(first) + len(second)
    assert meta["message_count"] == total
    assert meta["topics_with_message_count"][0]["message_count"] == total
    with open_bag(bag) as b:
        assert b.topics["/vbs/depth_setpoint"].message_count == total
    with AnyReader([bag]) as reader:
        got = [int(reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages()]
    assert got == first + second


def test_repair_bag_lists_every_file_for_a_bag_nobody_resumed(tmp_path):
    bag = tmp_path / "bag"
    _killed_writer(bag, count=800)
    scan = repair_bag(bag)
    assert [r.path.name for r in scan.repairs] == ["bag_0.mcap"]
    assert bag_is_complete(bag)
    with open_bag(bag) as b:
        assert 0 < b.message_count <= 800
