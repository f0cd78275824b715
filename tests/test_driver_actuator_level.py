"""The driver over DDS from separate nodes: the actuator-level interface for stacks with their
own depth loop (ballast/percent_command, ballast/water_mass_setpoint, ballast/percent), its
scale, interlocks and authority; command authority on ballast/command (a second publisher
refused and reported, emergency surface from anyone, clear_failsafe)."""
from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from driver_peers import UnoSource, stamp, start_driver  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from vbs_interfaces.msg import ActuatorState, BallastCommand, PumpCommand  # noqa: E402


def status(diags, name):
    for arr in reversed(diags):
        for s in arr.status:
            if s.name == name:
                return s, {v.key: v.value for v in s.values}
    return None, {}


def second_node(ros, name: str):
    node = rclpy.create_node(name, context=ros.context)
    ros.executor.add_node(node)
    return node


def test_percent_and_water_mass_setpoints_from_a_separate_node(ros, start_python, tmp_path):
    driver = start_driver(start_python, tmp_path)
    stack = second_node(ros, "my_auv_depth_loop")      # the other stack's node
    percent_cmd = stack.create_publisher(Float64, "ballast/percent_command", 10)
    water_cmd = stack.create_publisher(Float64, "ballast/water_mass_setpoint", 10)
    feedback = ros.collect(Float64, "ballast/percent")
    states = ros.collect(ActuatorState, "actuators/state")
    pumps = ros.collect(PumpCommand, "pump/command")
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    assert ros.wait_for(lambda: percent_cmd.get_subscription_count() > 0
                        and ros.node.count_subscribers("uno/telemetry") > 0, 20)
    uno = UnoSource(ros.node, depth_m=20.0)
    try:
        # 2.5 kg of water (initial_water_mass_kg) = neutral = 50 %
        assert ros.wait_for(lambda: len(feedback) >= 3, 10)
        assert feedback[-1].data == pytest.approx(50.0)

        def obeyed(pub, value, predicate):
            def check():
                pub.publish(Float64(data=value))
                return any(predicate(p) for p in pumps[-5:])
            pumps.clear()
            return ros.wait_for(check, 10, period_s=0.1)

        # 60 % = 3.0 kg: a fill (TARGET_MASS towards it)
        assert obeyed(percent_cmd, 60.0, lambda p: p.direction == 1), driver.output()
        # 2.0 kg set-point: a drain
        assert obeyed(water_cmd, 2.0, lambda p: p.direction == -1), driver.output()
        # outside 0-100 %: refused and counted, never clipped
        percent_cmd.publish(Float64(data=150.0))
        assert ros.wait_for(lambda: states and states[-1].rejected_commands >= 1, 5)
        assert ros.wait_for(lambda: "outside [0, 100]" in status(
            diags, "vbs_driver: commands")[1].get("last_reject_reason", ""), 5)
        assert status(diags, "vbs_driver: authority")[1].get("owner") == "/my_auv_depth_loop"
        # through the interlocks: at the rated depth a fill is refused
        uno.adc = (0.5 + 1025 * 9.81 * 60.5 / 0.4e6) * 1024 / 5.0 - 0.5
        assert obeyed(percent_cmd, 80.0, lambda p: p.direction == 0)
        assert ros.wait_for(lambda: any(s.limited_by == "rated_depth" for s in states[-5:]),
                            5, period_s=0.1)
        # a second stack on the same interface is refused: two publishers, no source. The
        # owner goes on publishing as a stack does (silent for command_timeout_s, 1 s, it
        # would be stale and lose the ownership: a loaded machine stretched the wait once)
        other = second_node(ros, "another_stack").create_publisher(
            Float64, "ballast/percent_command", 10)

        def owner_publishes_and(predicate):
            def check():
                percent_cmd.publish(Float64(data=80.0))
                return predicate()
            return check

        assert ros.wait_for(owner_publishes_and(lambda: other.get_subscription_count() > 0),
                            10, period_s=0.1)

        def refused():
            other.publish(Float64(data=10.0))
            s = status(diags, "vbs_driver: authority")[0]
            return bool(s) and "another_stack" in s.message

        assert ros.wait_for(owner_publishes_and(refused), 10, period_s=0.1), driver.output()
    finally:
        uno.stop()


def test_a_second_publisher_is_refused_and_emergency_surface_from_anyone_wins(
        ros, start_python, tmp_path):
    driver = start_driver(start_python, tmp_path)
    owner = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
    intruder_node = second_node(ros, "intruder")
    intruder = intruder_node.create_publisher(BallastCommand, "ballast/command", 10)
    pumps = ros.collect(PumpCommand, "pump/command")
    states = ros.collect(ActuatorState, "actuators/state")
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    clear = ros.node.create_client(Trigger, "clear_failsafe")
    assert ros.wait_for(lambda: owner.get_subscription_count() > 0
                        and intruder.get_subscription_count() > 0, 20)
    uno = UnoSource(ros.node, depth_m=20.0)

    def send(pub, source, mode, rate=0.0):
        m = BallastCommand(mode=mode, rate_kg_s=rate, source=source)
        m.header.stamp = stamp(uno.t)
        pub.publish(m)

    def drive(pub, source, mode, rate, predicate, timeout=10):
        def check():
            send(pub, source, mode, rate)
            return any(predicate(p) for p in pumps[-3:])
        pumps.clear()
        return ros.wait_for(check, timeout, period_s=0.1)

    try:
        assert ros.wait_for(lambda: len(states) > 3, 10)
        # the first source owns the driver: its fill is obeyed
        assert drive(owner, "/test_harness", BallastCommand.MODE_RATE, 0.05,
                     lambda p: p.direction == 1), driver.output()
        assert ros.wait_for(lambda: states[-1].command_source == "/test_harness", 5)
        # the intruder's drain is refused (the owner keeps commanding the fill)
        for _ in range(10):
            send(intruder, "/intruder", BallastCommand.MODE_RATE, -0.05)
            send(owner, "/test_harness", BallastCommand.MODE_RATE, 0.05)
            ros.wait_for(lambda: False, 0.1)
        assert not any(p.direction == -1 for p in pumps[-10:])
        s, values = status(diags, "vbs_driver: authority")
        assert ros.wait_for(lambda: status(diags, "vbs_driver: authority")[1].get(
            "refused /intruder"), 5)
        assert "/intruder" in status(diags, "vbs_driver: authority")[0].message
        # an emergency surface from the intruder is obeyed, and the owner cannot undo it
        send(intruder, "/intruder", BallastCommand.MODE_EMERGENCY_SURFACE)
        assert drive(owner, "/test_harness", BallastCommand.MODE_RATE, 0.05,
                     lambda p: p.direction == -1), driver.output()
        assert ros.wait_for(lambda: "emergency_surface" in states[-1].failsafe_reason, 5)
        # the operator clears it: the owner is obeyed again
        assert clear.wait_for_service(10)
        reply = clear.call(Trigger.Request(), 10)
        assert reply.success, reply.message
        assert drive(owner, "/test_harness", BallastCommand.MODE_RATE, 0.05,
                     lambda p: p.direction == 1), driver.output()
    finally:
        uno.stop()
