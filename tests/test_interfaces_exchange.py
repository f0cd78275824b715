"""Every vbs_interfaces type crosses a process boundary over real DDS (issue 2)."""
import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from peers.interface_peer import MESSAGE_TYPES  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402

from vbs_interfaces.action import GoToDepth  # noqa: E402
from vbs_interfaces.srv import Calibrate, InjectFault, SetMode  # noqa: E402


def _filled(msg_type):
    """A message of msg_type with every numeric/bool/string field set to a non-default value."""
    msg = msg_type()
    for i, (field, ftype) in enumerate(msg.get_fields_and_field_types().items()):
        value = getattr(msg, field)
        if isinstance(value, bool):
            setattr(msg, field, True)
        elif isinstance(value, float):
            setattr(msg, field, 1.5 + i)
        elif isinstance(value, int):
            setattr(msg, field, (i % 3) + 1 if ftype in ("int8", "uint8") else 1000 + i)
        elif isinstance(value, str):
            setattr(msg, field, f"value-{i}")
    msg.header.frame_id = "vbs"
    msg.header.stamp.sec = 42
    return msg


@pytest.fixture(scope="module")
def ros():
    """One RosHarness for the module (each test makes its own publishers, subscriptions and
    clients on it), shut down after the last test."""
    from conftest import RosHarness

    harness = RosHarness()
    yield harness
    harness.close()


@pytest.fixture(scope="module")
def peer(tmp_path_factory):
    """One interface peer process for the module: it echoes, answers and runs goals with no
    state kept between them; stopped after the last test."""
    from conftest import PYTHON, NodeProcess

    log = tmp_path_factory.mktemp("interface_peer") / "interface_peer.log"
    p = NodeProcess([PYTHON, "tests/peers/interface_peer.py"], log)
    try:
        assert p.wait_for_output("interface peer ready", 30), p.output()
        yield p
    finally:
        p.stop()


@pytest.mark.parametrize("msg_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_message_round_trips_through_second_process(ros, peer, msg_type):
    name = msg_type.__name__
    received = ros.collect(msg_type, f"echo_out/{name}")
    pub = ros.node.create_publisher(msg_type, f"echo_in/{name}", 10)
    sent = _filled(msg_type)
    # publish until the peer's echo arrives: the first messages before matching are lost
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and
                        ros.node.count_publishers(f"echo_out/{name}") > 0, 20)
    ok = ros.wait_for(lambda: (pub.publish(sent), bool(received))[1], 20, period_s=0.1)
    assert ok, peer.output()
    assert received[0] == sent


def test_services_answer_from_second_process(ros, peer):
    set_mode = ros.node.create_client(SetMode, "set_mode")
    calibrate = ros.node.create_client(Calibrate, "calibrate")
    inject = ros.node.create_client(InjectFault, "inject_fault")
    assert all(c.wait_for_service(20) for c in (set_mode, calibrate, inject))
    reply = set_mode.call(SetMode.Request(mode=SetMode.Request.MODE_EMERGENCY_SURFACE), 10)
    assert reply.success and reply.message == "mode 2"
    reply = calibrate.call(Calibrate.Request(kind=Calibrate.Request.KIND_FLOW_PULSES,
                                             known_volume_l=1.25), 10)
    assert reply.success and list(reply.values) == [1.0, 2.5]
    reply = inject.call(InjectFault.Request(kind=InjectFault.Request.KIND_LEAK, value=0.002,
                                            duration_s=30.0), 10)
    assert reply.success and reply.message == "kind 9 value 0.002 for 30.0 s"


def test_action_gives_feedback_and_result_from_second_process(ros, peer):
    client = ActionClient(ros.node, GoToDepth, "go_to_depth")
    assert client.wait_for_server(20)
    feedback = []
    goal = GoToDepth.Goal(target_depth_m=30.0, hold_time_s=5.0)
    goal_handle = client.send_goal(goal, feedback_callback=lambda f: feedback.append(f.feedback))
    assert goal_handle is not None
    assert goal_handle.status == 4  # action_msgs/GoalStatus.STATUS_SUCCEEDED
    assert goal_handle.result.success and goal_handle.result.final_depth_m == 30.0
    assert goal_handle.result.start_stamp.sec == 7 and goal_handle.result.energy_eq19_j == 12.5
    assert ros.wait_for(lambda: len(feedback) == 3, 5), feedback
    assert [round(f.current_depth_m, 6) for f in feedback] == [10.0, 20.0, 30.0]
