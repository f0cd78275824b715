"""Foxglove live and bags for every reader (issue 12), on one short graph run.

The launcher starts the graph with ``--foxglove`` (plant, driver, depth controller, recorder
with its default settings, the foxglove node), the test process sends one GoToDepth goal, and
a plain websocket client (tests/foxglove_client.py: the `websockets` package, no Foxglove
library) watches the run as the Foxglove app would: it receives the advertised channels,
subscribes, decodes ``/vbs/depth`` frames with mcap-ros2-support's decoder built from the
advertised schema text alone, publishes a ``depth_setpoint`` (the Publish panel's path) and
calls ``set_mode`` and ``emergency_surface`` (the Service Call panel's path). Then the
launcher is stopped and the recorded bag is decoded channel by channel, every message, with
mcap-ros2-support and with rosbags.
"""
from __future__ import annotations

import math
import re
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from foxglove_client import FoxgloveClient, ServiceCallFailed
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from test_graph_e2e import GRAPH_TOPICS
from vbs_bringup.bag.schema import message_definition

from vbs_sim import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = topics.DEFAULT_NAMESPACE
DEPTH = f"{NS}/{topics.DEPTH}"
STATUS = f"{NS}/{topics.CONTROLLER_STATUS}"
SETPOINT = f"{NS}/{topics.DEPTH_SETPOINT}"
SET_MODE = f"{NS}/{topics.SET_MODE}"
EMERGENCY = f"{NS}/{topics.EMERGENCY_SURFACE}"
GOAL_DEPTH_M = 5.0         # the GoToDepth goal the test process sends (~3 s wall)
PUBLISHED_SETPOINT_M = 1.0  # what the client publishes on depth_setpoint afterwards
MODE_IDLE, MODE_EMERGENCY = 0, 2   # vbs_interfaces/srv/SetMode
WAIT_S = 60.0              # [s, wall] for any one step of the run (it takes ~10 s in all)


class _Codec:
    """rosbags' CDR serializer for one type, built from a schema text alone."""

    def __init__(self, text: str, name: str) -> None:
        self.store = get_typestore(Stores.EMPTY)
        types = get_types_from_msg(text, name)
        self.name = next(iter(types))           # rosbags' own spelling of the name
        self.store.register(types)

    def encode(self, **fields) -> bytes:
        return bytes(self.store.serialize_cdr(self.store.types[self.name](**fields), self.name))

    def decode(self, data: bytes):
        return self.store.deserialize_cdr(data, self.name)


def _mcap_decoder(channel: dict):
    """mcap-ros2-support's decoder built from an advertised channel's schema text."""
    schema = Schema(id=1, name=channel["schemaName"], encoding=channel["schemaEncoding"],
                    data=channel["schema"].encode())
    return DecoderFactory().decoder_for(channel["encoding"], schema)


@dataclass
class LiveRun:
    client: FoxgloveClient
    run_dir: Path
    launcher_code: int
    log: str
    goal_result: object
    setpoint_echoed: bool
    answers: dict[str, object]


def _goal_client(ros):
    """An action client created early: discovery completes while the graph starts (a goal
    sent right after the server appears can lose its response)."""
    from rclpy.action import ActionClient

    from vbs_interfaces.action import GoToDepth

    return ActionClient(ros.node, GoToDepth, f"{NS}/{topics.GO_TO_DEPTH}")


def _send_goal(ros, client, depth_m: float):
    from vbs_interfaces.action import GoToDepth

    assert client.wait_for_server(timeout_sec=WAIT_S), "no go_to_depth server"
    goal = GoToDepth.Goal(target_depth_m=depth_m, hold_time_s=2.0, tolerance_m=0.5,
                          timeout_s=120.0)
    sent = client.send_goal_async(goal)
    assert ros.wait_for(sent.done, WAIT_S) and sent.result().accepted
    result = sent.result().get_result_async()
    assert ros.wait_for(result.done, WAIT_S * 2), "the goal did not finish"
    return result.result().result


def _decode_status(client: FoxgloveClient, frame):
    return _mcap_decoder(client.channels[STATUS])(frame.payload)


def _operate(client: FoxgloveClient, ros, goals, launcher) -> tuple[object, bool, dict]:
    """What an operator does in the Foxglove app, during the run."""
    goal_result = _send_goal(ros, goals, GOAL_DEPTH_M)
    answers: dict[str, object] = {}
    # Publish panel: depth_setpoint, encoded from the advertised schema; the client watches
    # its own message come back from the ROS graph on the topic's channel
    setpoint = client.channels[SETPOINT]
    payload = _Codec(setpoint["schema"], setpoint["schemaName"]).encode(data=PUBLISHED_SETPOINT_M)
    decode_setpoint = _mcap_decoder(setpoint)
    channel_id = client.advertise(SETPOINT, setpoint["schemaName"])
    # the client's channel is a publisher in the graph now: let the recorder take it too
    assert launcher.wait_for_output(f"recording {SETPOINT}", WAIT_S), launcher.output()[-3000:]
    echoed = False
    deadline = time.monotonic() + WAIT_S
    while not echoed and time.monotonic() < deadline:
        client.publish(channel_id, payload)
        echoed = client.wait_for(lambda: any(
            decode_setpoint(f.payload).data == PUBLISHED_SETPOINT_M
            for f in client.frames.get(SETPOINT, [])), 0.5)
    for _ in range(3):     # DDS matching of the recorder's new subscription takes a moment
        client.publish(channel_id, payload)
        time.sleep(0.3)
    client.wait_for(lambda: any(_decode_status(client, f).setpoint_depth_m ==
                                PUBLISHED_SETPOINT_M for f in client.frames.get(STATUS, [])[-20:]),
                    WAIT_S)
    # Service Call panel: requests encoded from the advertised request schemas
    for name, fields, mode_after in ((SET_MODE, {"mode": 7}, None),
                                     (EMERGENCY, {}, MODE_EMERGENCY),
                                     (SET_MODE, {"mode": MODE_IDLE}, MODE_IDLE)):
        service = client.services[name]
        req, resp = service["request"], service["response"]
        request = _Codec(req["schema"], req["schemaName"]).encode(**fields)
        try:
            raw = client.call(name, request)
            answers[f"{name} {fields}"] = _Codec(resp["schema"], resp["schemaName"]).decode(raw)
        except ServiceCallFailed as exc:
            answers[f"{name} {fields}"] = exc
        if mode_after is not None:
            seen = len(client.frames.get(STATUS, []))
            client.wait_for(lambda m=mode_after, n=seen: any(
                _decode_status(client, f).mode == m for f in client.frames[STATUS][n:]), WAIT_S)
    return goal_result, echoed, answers


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    from conftest import NodeProcess, RosHarness

    tmp = tmp_path_factory.mktemp("live")
    launcher = NodeProcess([sys.executable, "-m", "vbs_bringup.launcher", "--sim-time",
                            "--nodes", "recorder,plant,driver,depth_controller", "--foxglove",
                            "-p", "foxglove.port:=0", "--runs-dir", str(tmp),
                            "--run-name", "live", "--no-summary"], tmp / "launch.log")
    ros = RosHarness("live_view_operator")
    goals = _goal_client(ros)
    client = None
    try:
        assert launcher.wait_for_output("foxglove: serving ws://", WAIT_S), launcher.output()
        port = re.search(r"serving ws://127\.0\.0\.1:(\d+)", launcher.output()).group(1)
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        assert client.wait_for(lambda: set(GRAPH_TOPICS) | {SETPOINT} <= set(client.channels)
                               and {SET_MODE, EMERGENCY} <= set(client.services), WAIT_S), (
            f"advertised {sorted(client.channels)}, services {sorted(client.services)}; "
            f"{client.closed}\n{launcher.output()[-3000:]}")
        for topic in (DEPTH, STATUS, topics.CLOCK, SETPOINT):
            client.subscribe(topic)
        for topic in GRAPH_TOPICS:   # the bag holds the goal: the recorder is recording
            assert launcher.wait_for_output(f"recording {topic} [", WAIT_S), topic
        goal_result, echoed, answers = _operate(client, ros, goals, launcher)
    finally:
        ros.close()
        code = launcher.stop()
        if client is not None:
            client.close()
    return LiveRun(client, tmp / "live", code, launcher.output(), goal_result, echoed, answers)


# --- Foxglove live --------------------------------------------------------------------------
def test_server_offers_client_publish_services_and_simulated_time(live_run):
    info = live_run.client.server_info
    assert live_run.client.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
    assert {"clientPublish", "services", "time"} <= set(info["capabilities"]), info
    assert info["supportedEncodings"] == ["cdr"]


def test_every_graph_topic_is_advertised_with_the_recorders_schema_text(live_run):
    channels = live_run.client.channels
    for topic, type_name in GRAPH_TOPICS.items():
        c = channels[topic]
        assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == (
            "cdr", type_name, "ros2msg"), c
        assert c["schema"] == message_definition(type_name).text, topic
    with open(_mcap_file(live_run), "rb") as f:   # the very text the bag holds
        summary = make_reader(f).get_summary()
    bag_schemas = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    for topic in GRAPH_TOPICS:
        assert bag_schemas[topic].data.decode() == channels[topic]["schema"], topic
    assert not any(part.startswith("_") for t in channels for part in t.split("/")), \
        "hidden topics are not advertised by default"


def test_depth_frames_decode_with_the_advertised_schema_and_are_the_bags_bytes(live_run):
    frames = live_run.client.frames[DEPTH]
    decode = _mcap_decoder(live_run.client.channels[DEPTH])
    depths, stamps, lags = [], [], []
    for frame in frames:
        msg = decode(frame.payload)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        lags.append(frame.log_time_ns - stamp_ns)
        depths.append(-msg.pose.pose.position.z)
        stamps.append(stamp_ns)
    assert len(frames) > 100, len(frames)
    assert all(math.isfinite(d) for d in depths) and max(depths) > GOAL_DEPTH_M - 0.5, max(depths)
    assert stamps == sorted(stamps)
    # log time = receive time on the node's simulated clock, i.e. the last /clock it took:
    # that can trail a message stamped at the newest time by a frame (0.1 s), and lag it by a
    # frame or two typically (at ~13x real time 0.1 s wall is 1.3 s simulated: a busy
    # machine shows seconds at times, never a different part of the run)
    lags.sort()
    assert lags[0] >= -100_000_000, lags[0]
    assert lags[len(lags) // 2] <= 500_000_000, lags[len(lags) // 2]
    assert lags[-1] < 20_000_000_000, lags[-1]
    # no re-encoding: from the recorder's first /vbs/depth message on (it may join the graph
    # later than the foxglove node), every forwarded payload is byte for byte one of the bag's
    with AnyReader([live_run.run_dir / "bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == DEPTH]
        recorded = [(reader.deserialize(raw, c.msgtype).header.stamp, bytes(raw))
                    for c, _, raw in reader.messages(connections=conns)]
    first = recorded[0][0].sec * 1_000_000_000 + recorded[0][0].nanosec
    recorded_payloads = {raw for _, raw in recorded}
    last = recorded[-1][0].sec * 1_000_000_000 + recorded[-1][0].nanosec
    # (the launcher stops the recorder last, yet the last ~0.1 s wall that a stopping driver
    # published can miss it: compare what both saw)
    compared = [f for f, stamp in zip(frames, stamps, strict=True) if first <= stamp <= last]
    assert len(compared) > 100, (len(compared), len(frames), first, last)
    missing = [f for f in compared if f.payload not in recorded_payloads]
    assert not missing, f"{len(missing)} of {len(compared)} forwarded payloads are not in the bag"


def test_server_time_is_the_simulated_clock(live_run):
    client = live_run.client
    decode = _mcap_decoder(client.channels[topics.CLOCK])
    clock_ns = {m.clock.sec * 1_000_000_000 + m.clock.nanosec
                for m in map(decode, (f.payload for f in client.frames[topics.CLOCK]))}
    times = client.times_ns
    assert len(times) > 100 and times == sorted(times)
    assert times[-1] > 10_000_000_000, "simulated seconds, not wall-clock epoch nanoseconds"
    assert times[-1] < 10**12
    shared = set(times) & clock_ns
    assert len(shared) > 0.5 * len(clock_ns), "the server time is the /clock the graph runs on"


def test_a_client_publishes_depth_setpoint_into_the_graph(live_run):
    assert live_run.setpoint_echoed, "the published setpoint never came back from ROS"
    statuses = [_decode_status(live_run.client, f) for f in live_run.client.frames[STATUS]]
    assert any(s.setpoint_depth_m == PUBLISHED_SETPOINT_M for s in statuses), \
        "the depth controller did not take the published setpoint"
    with AnyReader([live_run.run_dir / "bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == SETPOINT]
        data = [reader.deserialize(raw, c.msgtype).data for c, _, raw in
                reader.messages(connections=conns)]
    assert PUBLISHED_SETPOINT_M in data, data


def test_services_answer_through_the_websocket(live_run):
    answers = live_run.answers
    refused = answers[f"{SET_MODE} {{'mode': 7}}"]
    assert not refused.success and "unknown mode 7" in refused.message, refused
    emergency = answers[f"{EMERGENCY} {{}}"]
    assert emergency.success, emergency
    idle = answers[f"{SET_MODE} {{'mode': {MODE_IDLE}}}"]
    assert idle.success, idle
    modes = [_decode_status(live_run.client, f).mode for f in live_run.client.frames[STATUS]]
    first_emergency = modes.index(MODE_EMERGENCY)
    assert MODE_IDLE in modes[first_emergency:], "set_mode idle took effect after the emergency"


# --- bags for every reader ------------------------------------------------------------------
def _mcap_file(run: LiveRun) -> Path:
    files = sorted((run.run_dir / "bag").glob("*.mcap"))
    assert files, f"no bag in {run.run_dir}: {run.log[-3000:]}"
    return files[0]


def test_the_run_ended_cleanly(live_run):
    assert live_run.launcher_code in (0, 130, -2), live_run.log[-3000:]
    assert re.search(r"received (\d+), written \1, dropped 0\)", live_run.log), live_run.log[-3000:]
    assert live_run.goal_result.message, "the goal ran to a result (its feedback is in the run)"


def test_every_channel_of_the_default_recording_decodes_with_mcap_ros2(live_run):
    """mcap-ros2-support reads the schema text alone, as Foxglove-style tools do."""
    factory, decoders, counts, failures = DecoderFactory(), {}, {}, {}
    with open(_mcap_file(live_run), "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic in failures:
                continue
            try:
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                decoders[schema.id](message.data)
            except Exception as exc:  # any decoder error: name the channel, keep going
                failures[channel.topic] = f"{schema.name}: {type(exc).__name__}: {exc}"
                continue
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert not failures, f"channels mcap-ros2-support cannot decode: {failures}"
    assert set(GRAPH_TOPICS) <= set(counts), sorted(counts)
    with open(_mcap_file(live_run), "rb") as f:   # and in one pass, as a viewer reads it
        decoded = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]
                                             ).iter_decoded_messages())
    assert decoded == sum(counts.values())


def test_every_channel_of_the_default_recording_decodes_with_rosbags(live_run):
    counts, failures = {}, {}
    with AnyReader([live_run.run_dir / "bag"]) as reader:
        for conn, _, raw in reader.messages():
            try:
                reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # any decoder error: name the channel, keep going
                failures.setdefault(conn.topic, f"{conn.msgtype}: {exc}")
                continue
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert not failures, f"channels rosbags cannot decode: {failures}"
    assert set(GRAPH_TOPICS) <= set(counts), sorted(counts)


def test_client_encoded_cdr_matches_what_ros_publishes():
    """The test's own encoder (rosbags from the schema text) writes the CDR rclpy would."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    text = message_definition("std_msgs/msg/Float64").text
    ours = _Codec(text, "std_msgs/msg/Float64").encode(data=PUBLISHED_SETPOINT_M)
    assert ours == serialize_message(Float64(data=PUBLISHED_SETPOINT_M))
    assert struct.unpack("<d", ours[4:12])[0] == PUBLISHED_SETPOINT_M
