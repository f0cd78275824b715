"""The foxglove node alone (no graph): what a client may publish and what it may not, and a
service call whose ROS server is this test. The whole graph with --foxglove is in
tests/test_live_view_and_bag_readers.py."""
from __future__ import annotations

import re
import struct
import time

import pytest
from foxglove_client import FoxgloveClient, ServiceCallFailed

pytestmark = pytest.mark.ros

NS = "/fxnode"
SETPOINT = f"{NS}/depth_setpoint"
FLOAT64 = "std_msgs/msg/Float64"


def _cdr_float64(value: float) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<d", value)   # CDR little endian + float64


@pytest.fixture
def node_and_client(start_python, ros):
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    received = ros.collect(Float64, SETPOINT)        # the topic exists: this test subscribes
    calls = []

    def on_trigger(_request, response):
        calls.append(1)
        response.success, response.message = True, "emergency surface engaged (test server)"
        return response

    ros.node.create_service(Trigger, f"{NS}/emergency_surface", on_trigger)
    node = start_python("-m", "vbs_bringup.nodes.foxglove_node", "--ros-args",
                        "-r", f"__ns:={NS}", "-p", "port:=0", "-p", "discovery_period_s:=0.2",
                        name="foxglove")
    assert node.wait_for_output("serving ws://", 30), node.output()
    port = re.search(r"serving ws://127\.0\.0\.1:(\d+)", node.output()).group(1)
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    assert client.wait_for(lambda: SETPOINT in client.channels
                           and f"{NS}/emergency_surface" in client.services, 30), node.output()
    yield node, client, received, calls
    client.close()


def test_only_the_allowed_topic_with_its_own_type_and_cdr_may_be_published(node_and_client, ros):
    node, client, received, _ = node_and_client
    refused = [client.advertise(f"{NS}/pump/command", "vbs_interfaces/msg/PumpCommand"),
               client.advertise(SETPOINT, FLOAT64, encoding="json"),
               client.advertise(SETPOINT, "std_msgs/msg/Int32")]
    assert client.wait_for(lambda: len(client.statuses) >= 3, 10), client.statuses
    texts = " | ".join(s["message"] for s in client.statuses)
    assert "not allowed" in texts and "encoding 'json' refused" in texts, texts
    assert "carries std_msgs/msg/Float64" in texts, texts
    for channel in refused:
        client.publish(channel, _cdr_float64(30.0))
    channel = client.advertise(SETPOINT, FLOAT64)
    client.publish(channel, b"garbage!garbage!")          # not CDR of a Float64: dropped
    assert client.wait_for(lambda: any("not a valid Float64" in s["message"]
                                       for s in client.statuses), 10), client.statuses
    time.sleep(1.0)
    assert received == [], "a refused channel or an invalid message reached the graph"
    deadline = time.monotonic() + 20   # DDS matching of the node's new publisher first
    while not received and time.monotonic() < deadline:
        client.publish(channel, _cdr_float64(12.5))
        ros.wait_for(lambda: bool(received), 0.5)
    assert [m.data for m in received][:1] == [12.5], node.output()
    assert all(m.data == 12.5 for m in received), "nothing of the refused channels got through"


def test_a_service_call_reaches_the_ros_server_and_comes_back(node_and_client):
    _, client, _, calls = node_and_client
    raw = client.call(f"{NS}/emergency_surface", b"\x00\x01\x00\x00\x00")   # empty request
    ok, n = struct.unpack_from("<?3xI", raw, 4)
    assert ok and raw[12:12 + n - 1] == b"emergency surface engaged (test server)", raw
    assert calls == [1]
    with pytest.raises(ServiceCallFailed, match="emergency_surface"):
        client.call(f"{NS}/emergency_surface", b"\x00")   # not a CDR Trigger request


# --- the ROS-free part (vbs_bringup.foxglove_bridge) ---------------------------------------
def test_a_topic_is_watched_from_its_first_client_subscription_to_its_last():
    from vbs_bringup.foxglove_bridge import SubscriberCounts

    counts = SubscriberCounts()
    assert counts.add("/a") and not counts.add("/a")        # subscribe once, on the first
    assert not counts.remove("/a") and "/a" in counts
    assert counts.remove("/a") and "/a" not in counts       # unsubscribe on the last
    assert not counts.remove("/a")                          # an extra unsubscribe: nothing


def test_service_schemas_are_the_sections_of_the_srv_file():
    import sys
    from pathlib import Path

    from vbs_bringup.foxglove_bridge import service_schema_of

    schema = service_schema_of("vbs_interfaces/srv/SetMode")
    srv = (Path(sys.prefix) / "share/vbs_interfaces/srv/SetMode.srv").read_text()
    request, response = srv.split("---\n")
    assert schema.name == "vbs_interfaces/srv/SetMode"
    assert (schema.request.encoding, schema.request.schema.encoding) == ("cdr", "ros2msg")
    assert schema.request.schema.name == "vbs_interfaces/srv/SetMode_Request"
    assert schema.request.schema.data.decode() == request
    assert schema.response.schema.data.decode() == response
    empty = service_schema_of("std_srvs/srv/Trigger").request.schema
    assert empty.data == b"" and empty.name == "std_srvs/srv/Trigger_Request"


def test_the_launcher_checks_its_parameters_before_anything_starts(tmp_path, capsys):
    """(--foxglove starting it next to the graph: tests/test_live_view_and_bag_readers.py)"""
    from vbs_bringup import launcher

    assert "foxglove" not in launcher.parse_args([]).nodes.split(","), "only when asked"
    code = launcher.main(["--foxglove", "-p", "foxglove.port:=70000", "--runs-dir",
                          str(tmp_path), "--run-name", "bad"])
    assert code == 2 and not (tmp_path / "bad").exists()
    assert "foxglove: port = 70000" in capsys.readouterr().err
