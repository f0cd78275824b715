"""Replay a bag into a fresh graph and record it again: the sequence must be reproduced."""
import pytest
from rosbags.typesys import Stores, get_typestore
from vbs_bringup.bag.playback import PlaybackOptions, schedule
from vbs_bringup.bag.qos import QosProfile
from vbs_bringup.bag.reader import BagMessage, open_bag
from vbs_bringup.bag.writer import BagWriter

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
COUNT = 300
T0_NS = 1_700_000_000_000_000_000  # an epoch time, like a wall-clock recording
DT_NS = 10_000_000                 # 100 Hz


def _source_bag(path):
    """3 topics x 300 messages at 100 Hz with the offered QoS of a real recording."""
    offer = [QosProfile(history="unknown", depth=0)]
    with BagWriter(path) as w:
        w.add_topic("/vbs/pressure", "sensor_msgs/msg/FluidPressure", qos_profiles=offer)
        w.add_topic("/vbs/depth_setpoint", "std_msgs/msg/Float64", qos_profiles=offer)
        w.add_topic("/vbs/plant/tank", "vbs_interfaces/msg/TankState", qos_profiles=offer)
        tank_type = _tank_type()
        for i in range(COUNT):
            t = T0_NS + i * DT_NS
            stamp = T["builtin_interfaces/msg/Time"](*divmod(t, 10**9))
            header = T["std_msgs/msg/Header"](stamp, f"f{i}")
            w.write("/vbs/pressure", bytes(STORE.serialize_cdr(
                T["sensor_msgs/msg/FluidPressure"](header, 1e5 + i, 1.0),
                "sensor_msgs/msg/FluidPressure")), t)
            w.write("/vbs/depth_setpoint", bytes(STORE.serialize_cdr(
                T["std_msgs/msg/Float64"](0.1 * i), "std_msgs/msg/Float64")), t + 1)
            w.write("/vbs/plant/tank", bytes(tank_type.serialize_cdr(
                tank_type.types["vbs_interfaces/msg/TankState"](
                    header, 0.01 * i, 1e-5 * i, 0.001 * i, 1.2e-3, 2e5 + i, 0.0,
                    False, i == 0, False),
                "vbs_interfaces/msg/TankState")), t + 2)
    return path


def _tank_type():
    from rosbags.typesys import get_types_from_msg
    from vbs_bringup.bag.schema import message_definition
    store = get_typestore(Stores.ROS2_JAZZY)
    d = message_definition("vbs_interfaces/msg/TankState")
    store.register(get_types_from_msg(d.text, d.type_name))
    return store


def _decoded(bag_dir):
    with open_bag(bag_dir) as bag:
        out = {}
        for m, msg in bag.decoded():
            out.setdefault(m.topic, []).append((m.log_time_ns, repr(msg), msg))
        return out


def _record_replay(start_python, tmp_path, replay_params, recorder_params=()):
    src = _source_bag(tmp_path / "source")
    out = tmp_path / "replayed"
    rec_args = ["-m", "vbs_bringup.nodes.recorder_node", "--ros-args",
                "-p", f"output:={out}", "-p", "namespace:=/vbs"]
    for p in recorder_params:
        rec_args += ["-p", p]
    rec = start_python(*rec_args, name="recorder")
    assert rec.wait_for_output("recorder ready", 30), rec.output()
    args = ["-m", "vbs_bringup.nodes.replay_node", "--ros-args", "-p", f"bag:={src}",
            "-p", "wait_for_subscribers_s:=20.0"]
    for p in replay_params:
        args += ["-p", p]
    play = start_python(*args, name="replay")
    assert play.wait_for_output("replay done", 60), play.output()
    play.proc.wait(timeout=20)
    assert play.proc.returncode == 0, play.output()
    rec.stop()
    log = rec.log_path.read_text()
    assert "Traceback" not in log, log
    return _decoded(src), _decoded(out), log


pytestmark = pytest.mark.ros


def test_replay_as_fast_as_possible_reproduces_count_order_and_content(start_python, tmp_path):
    pytest.importorskip("rclpy")
    source, replayed, log = _record_replay(
        start_python, tmp_path, ["rate:=0.0", "remap:=['/vbs/plant/tank:=/vbs/tank_replayed']"])
    assert set(replayed) == {"/vbs/pressure", "/vbs/depth_setpoint", "/vbs/tank_replayed"}, log
    for src_topic, dst_topic in [("/vbs/pressure", "/vbs/pressure"),
                                 ("/vbs/depth_setpoint", "/vbs/depth_setpoint"),
                                 ("/vbs/plant/tank", "/vbs/tank_replayed")]:
        assert [m for _, m, _ in replayed[dst_topic]] == [m for _, m, _ in source[src_topic]], dst_topic


@pytest.mark.long
def test_replay_at_double_rate_from_offset_publishes_bag_clock(start_python, tmp_path):
    pytest.importorskip("rclpy")
    source, replayed, log = _record_replay(
        start_python, tmp_path,
        ["rate:=2.0", "start_offset_s:=1.0", "publish_clock:=true", "topics:=['/vbs/pressure']"])
    skipped = int(1.0e9 / DT_NS)  # 1 s of bag time at 100 Hz
    assert [m for _, m, _ in replayed["/vbs/pressure"]] == [
        m for _, m, _ in source["/vbs/pressure"]][skipped:]
    times = [t for t, _, _ in replayed["/vbs/pressure"]]
    # (COUNT - skipped - 1) * 10 ms of bag time at rate 2 -> ~0.995 s of wall time; the
    # tolerance covers scheduler jitter of a loaded 2-core machine
    assert (times[-1] - times[0]) / 1e9 == pytest.approx((COUNT - skipped - 1) * DT_NS / 2e9,
                                                         abs=0.15)
    clock = replayed["/clock"]
    values = [c.clock.sec * 10**9 + c.clock.nanosec for _, _, c in clock]
    assert len(clock) >= COUNT - skipped
    assert values == sorted(values)
    assert T0_NS + 10**9 <= values[0] and values[-1] <= T0_NS + (COUNT - 1) * DT_NS + 2


def _msgs(times_ns):
    return [BagMessage("/a", "std_msgs/msg/Float64", t, b"") for t in times_ns]


def test_schedule_scales_offsets_skips_the_start_and_loops():
    msgs = _msgs([0, 1_000_000_000, 2_000_000_000, 3_000_000_000])
    plan = list(schedule(msgs, 0, PlaybackOptions(rate=2.0, start_offset_s=1.0)))
    assert [s.wall_offset_s for s in plan] == [0.0, 0.5, 1.0]
    fast = list(schedule(msgs, 0, PlaybackOptions(rate=0.0)))
    assert [s.wall_offset_s for s in fast] == [0.0] * 4
    looped = list(schedule(msgs, 0, PlaybackOptions(loop=True), passes=3))
    assert [s.pass_index for s in looped] == [0] * 4 + [1] * 4 + [2] * 4
    with pytest.raises(ValueError, match="rate"):
        PlaybackOptions(rate=-1.0)
