"""The recorder node as a separate process over real DDS, read back with rosbags."""
import os
import re
import signal
import time

import pytest
from rosbags.highlevel import AnyReader
from vbs_bringup.bag.reader import BagDamagedError, check_mcap_file, open_bag
from vbs_bringup.bag.schema import message_definition

pytestmark = pytest.mark.ros
pytest.importorskip("rclpy")

COUNT = 300      # 3 s at 100 Hz on each of 3 topics
RATE_HZ = 100.0
STREAMS = ["/vbs/depth_setpoint", "/vbs/pressure", "/vbs/tank"]


def _recorder(start_python, out, *params):
    args = ["-m", "vbs_bringup.nodes.recorder_node", "--ros-args",
            "-p", f"output:={out}", "-p", "namespace:=/vbs"]
    for p in params:
        args += ["-p", p]
    rec = start_python(*args, name="recorder")
    assert rec.wait_for_output("recorder ready", 30), rec.output()
    return rec


def _stop(proc):
    """SIGINT the process (as Ctrl-C would); its exit code and full log."""
    rc = proc.stop()
    return rc, proc.log_path.read_text(errors="replace")


def _publisher(start_python, *extra):
    return start_python("tests/peers/bag_publisher.py", "--count", str(COUNT),
                        "--rate-hz", str(RATE_HZ), *extra, name="bag_publisher")


def test_no_message_lost_at_100hz_and_bag_is_complete(start_python, tmp_path):
    out = tmp_path / "bag"
    rec = _recorder(start_python, out)
    pub = _publisher(start_python)
    assert pub.wait_for_output("publisher done", 60), pub.output()
    assert rec.wait_for_output("recording /vbs/tank", 5)
    rc, log = _stop(rec)
    assert rc == 0, log
    assert "Traceback" not in log, log
    assert re.search(r"received (\d+), written \1, dropped 0\)", log), log

    with AnyReader([out]) as reader:
        by_topic = {}
        for c, t_ns, raw in reader.messages():
            by_topic.setdefault(c.topic, []).append((t_ns, reader.deserialize(raw, c.msgtype)))
        conns = {c.topic: c for c in reader.connections}
    for topic in STREAMS:
        assert len(by_topic[topic]) == COUNT, topic   # count in == count out
    # order and content: the publisher encodes the index in each message
    assert [m.data for _, m in by_topic["/vbs/depth_setpoint"]] == [0.25 * i for i in range(COUNT)]
    assert [m.fluid_pressure for _, m in by_topic["/vbs/pressure"]] == [
        101325.0 + 10.0 * i for i in range(COUNT)]
    assert [m.header.frame_id for _, m in by_topic["/vbs/tank"]] == [
        f"f{i}" for i in range(COUNT)]
    # log time = receive time on the node's (wall) clock: ~3 s of data
    times = [t for t, _ in by_topic["/vbs/pressure"]]
    assert (times[-1] - times[0]) / 1e9 == pytest.approx((COUNT - 1) / RATE_HZ, rel=0.2)
    # a transient_local publisher that published before the recorder subscribed is caught
    assert [m.data for _, m in by_topic["/vbs/latched"]] == ["latched before any subscriber"]
    # hidden topics (an action's feedback among them) stay out by default, as in rosbag2
    assert "/vbs/go_to_depth/_action/feedback" not in by_topic
    assert "/vbs/_hidden" not in by_topic
    # schema text of a nested type is what rosbag2 writes; QoS and hash metadata are present
    fp = conns["/vbs/pressure"]
    assert fp.msgdef.data == message_definition("sensor_msgs/msg/FluidPressure").text
    assert fp.digest.startswith("RIHS01_")
    assert fp.ext.offered_qos_profiles[0].reliability.name == "RELIABLE"
    assert conns["/vbs/latched"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_mid_stream_leaves_a_readable_bag(start_python, tmp_path, sig):
    out = tmp_path / "bag"
    # the stream goes on after the signal, so the drain never goes quiet and ends at its
    # timeout: 1 s of it, not the default 5 s (the same path: drain, close, a complete bag)
    rec = _recorder(start_python, out, "drain_timeout_s:=1.0")
    pub = start_python("tests/peers/bag_publisher.py", "--count", "100000", "--rate-hz", "200",
                       name="bag_publisher")
    assert rec.wait_for_output("recording /vbs/tank", 30), rec.output()
    time.sleep(1.0)
    os.killpg(rec.proc.pid, sig)
    rec.proc.wait(timeout=15)
    assert rec.proc.returncode == 0, rec.output()
    assert "Traceback" not in rec.output()
    pub.stop()
    with open_bag(out) as bag:        # no recover=True: the file is complete
        counts = {t: info.message_count for t, info in bag.topics.items()}
        assert all(counts[t] > 50 for t in STREAMS), counts
        assert sum(1 for _ in bag.messages()) == bag.message_count


def test_sim_time_log_times_follow_clock(start_python, tmp_path):
    out = tmp_path / "bag"
    rec = _recorder(start_python, out, "use_sim_time:=true")
    pub = _publisher(start_python, "--clock")
    assert pub.wait_for_output("publisher done", 60), pub.output()
    rc, log = _stop(rec)
    assert rc == 0, log
    with open_bag(out) as bag:
        assert bag.topics["/clock"].message_count == COUNT
        times = [m.log_time_ns for m in bag.messages(["/vbs/pressure"])]
    # sim time runs 0 .. (COUNT-1)/RATE_HZ s; each message is stamped with the latest /clock
    # the recorder had received (never later than the sim time of the message's own set)
    assert len(times) == COUNT
    assert times == sorted(times)
    assert 0 <= times[0] and times[-1] <= int((COUNT - 1) / RATE_HZ * 1e9)
    assert times[-1] >= int((COUNT - 10) / RATE_HZ * 1e9)


def test_bad_output_parameter_is_reported_without_traceback(start_python, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    rec = start_python("-m", "vbs_bringup.nodes.recorder_node", "--ros-args",
                       "-p", f"output:={tmp_path / 'full'}", name="recorder")
    rec.proc.wait(timeout=30)
    assert rec.proc.returncode == 2
    assert "not empty" in rec.output() and "Traceback" not in rec.output()


def test_hidden_topics_are_an_opt_in(start_python, tmp_path):
    """include_hidden records the action's feedback (rosbags decodes it; mcap-ros2-support
    refuses its type name, which is why it is off by default: README)."""
    out = tmp_path / "bag"
    rec = _recorder(start_python, out, "include_hidden:=true")
    pub = start_python("tests/peers/bag_publisher.py", "--count", "20", "--rate-hz", "100",
                       "--wait-hidden", name="bag_publisher")
    assert pub.wait_for_output("publisher done", 60), pub.output()
    time.sleep(0.5)
    rc, log = _stop(rec)
    assert rc == 0, log
    with AnyReader([out]) as reader:
        msgs = {c.topic: reader.deserialize(raw, c.msgtype)
                for c, _, raw in reader.messages()}
    assert msgs["/vbs/go_to_depth/_action/feedback"].feedback.phase == "travel"
    assert msgs["/vbs/_hidden"].data == -1.0


def _indices(bag_dir):
    """The message index the publisher encodes in /vbs/depth_setpoint, file by file, read
    with mcap-ros2-support (the schema text alone, as Foxglove does)."""
    import yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    per_file = []
    for name in meta["relative_file_paths"]:
        with open(bag_dir / name, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            per_file.append([round(m.data / 0.25) for _, ch, _, m
                             in reader.iter_decoded_messages()
                             if ch.topic == "/vbs/depth_setpoint"])
    return meta, per_file


def test_a_killed_recorder_resumes_into_the_next_split_file(start_python, tmp_path):
    """SIGKILL leaves bag_0.mcap without its footer; a recorder started with resume:=true
    repairs it and goes on in bag_1.mcap; then every reader (open_bag without recover,
    rosbags on the folder, mcap-ros2-support file by file in the listed order) reads the
    whole bag as one sequence, up to the last chunk the killed recorder completed."""
    out = tmp_path / "bag"
    rec = _recorder(start_python, out, "flush_period_s:=0.2")
    # 7 s of stream: 3 s for the killed recorder, ~4 s left for the resumed one (it records
    # ~1 s after the kill here)
    pub = start_python("tests/peers/bag_publisher.py", "--count", "700", "--rate-hz", "100",
                       name="bag_publisher")
    assert rec.wait_for_output("recording /vbs/tank", 30), rec.output()
    time.sleep(3.0)
    os.killpg(rec.proc.pid, signal.SIGKILL)
    rec.proc.wait(timeout=10)
    with pytest.raises(BagDamagedError, match="did not close"):
        open_bag(out).close()
    assert "no MCAP footer" in check_mcap_file(out / "bag_0.mcap")
    again = _recorder(start_python, out, "resume:=true", "flush_period_s:=0.2")
    assert "resumed bag: bag_0.mcap: repaired" in again.output()
    assert pub.wait_for_output("publisher done", 60), pub.output()
    rc, log = _stop(again)
    assert rc == 0 and "Traceback" not in log, log
    meta, per_file = _indices(out)
    assert meta["relative_file_paths"] == ["bag_0.mcap", "bag_1.mcap"]
    first, second = per_file
    # at 100 Hz for 3 s: the killed recorder's completed chunks (0.2 s flush) hold >= 2 s
    assert len(first) >= 200 and first == list(range(first[0], first[0] + len(first)))
    assert second and second[0] > first[-1] and second == sorted(second)
    assert second[-1] == 699, "the resumed recorder took the rest of the stream"
    with open_bag(out) as bag:                          # complete: no recover needed
        assert bag.topics["/vbs/depth_setpoint"].message_count == len(first) + len(second)
    with AnyReader([out]) as reader:
        times = [t for _, t, _ in reader.messages()]
    assert times == sorted(times)
