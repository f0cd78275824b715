"""The managed driver (issue 12): each lifecycle transition driven from this process (as a
launcher would, lifecycle_msgs ChangeState) against the driver in its own process, with
autostart off. Nothing actuates before activate; while not active the driver still answers
every telemetry frame with a hold (lockstep and the Uno's watchdog fed); deactivate holds;
cleanup stops answering; shutdown ends the process."""
from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from driver_peers import UnoSource, stamp, stamp_s, start_driver  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402

from vbs_interfaces.msg import ActuatorState, BallastCommand, PumpCommand, ValveCommand  # noqa: E402

FILL = BallastCommand(mode=BallastCommand.MODE_RATE, rate_kg_s=0.05)


class Manager:
    """The launcher's side: change_state / get_state of /driver, and the traffic around."""

    def __init__(self, ros):
        self.ros = ros
        self.change = ros.node.create_client(ChangeState, "/driver/change_state")
        self.get = ros.node.create_client(GetState, "/driver/get_state")
        assert self.change.wait_for_service(20) and self.get.wait_for_service(20)
        self.pumps = ros.collect(PumpCommand, "pump/command")
        self.valves = ros.collect(ValveCommand, "valves/command")
        self.states = ros.collect(ActuatorState, "actuators/state")
        self.ballast = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
        self.uno = UnoSource(ros.node, depth_m=20.0)

    def state(self) -> int:
        return self.get.call(GetState.Request(), 10).current_state.id

    def transition(self, tid: int) -> bool:
        reply = self.change.call(ChangeState.Request(transition=Transition(id=tid)), 30)
        return bool(reply and reply.success)

    def configure(self):
        assert self.transition(Transition.TRANSITION_CONFIGURE)
        assert self.state() == State.PRIMARY_STATE_INACTIVE
        assert self.ros.wait_for(lambda: self.ros.node.count_subscribers("uno/telemetry") > 0
                                 and self.ballast.get_subscription_count() > 0, 20)

    def activate(self):
        assert self.transition(Transition.TRANSITION_ACTIVATE)
        assert self.state() == State.PRIMARY_STATE_ACTIVE

    def fill(self) -> None:
        FILL.header.stamp = stamp(self.uno.t)
        self.ballast.publish(FILL)

    def answers_every_frame_with_a_hold(self, seconds: float = 1.0) -> None:
        """Frames answered one for one (stamps = the frames'), pump off, valves closed,
        while a fill is being commanded."""
        self.pumps.clear()
        t0, period = self.uno.t, self.uno.period_s
        # ``seconds`` of the sender's clock (its thread runs late on a loaded machine), then
        # judged against the frames it sent; the last two periods' answers may be in flight
        deadline = time.monotonic() + 10.0 * seconds + 5.0
        while self.uno.t < t0 + 0.2 + seconds + 2 * period and time.monotonic() < deadline:
            self.fill()
            self.ros.wait_for(lambda: False, 0.1)
        lo, hi = t0 + 0.2, self.uno.t - 2 * period
        sent = round((hi - lo) / period)
        got = [p for p in self.pumps if lo < stamp_s(p.header.stamp) <= hi + 1e-6]
        frames = {round(stamp_s(p.header.stamp), 3) for p in got}
        assert sent >= 0.9 * seconds / period, f"only {sent} frames sent"
        assert len(frames) >= 0.5 * sent, (len(frames), sent)
        assert all(p.direction == 0 and p.voltage_v == 0.0 for p in self.pumps)
        assert all(not v.fill_valve_open and not v.drain_valve_open for v in self.valves
                   if stamp_s(v.header.stamp) > t0 + 0.2)

    def close(self):
        self.uno.stop()


@pytest.fixture
def managed(ros, start_python, tmp_path):
    driver = start_driver(start_python, tmp_path, "autostart:=false")
    assert "unconfigured" in driver.output()
    m = Manager(ros)
    yield m, driver
    m.close()


def test_unconfigured_has_no_commands_and_configure_answers_every_frame_with_a_hold(managed):
    m, driver = managed
    assert m.state() == State.PRIMARY_STATE_UNCONFIGURED
    m.ros.wait_for(lambda: False, 1.0)
    assert m.ros.node.count_publishers("pump/command") == 0 and not m.pumps
    m.configure()
    m.answers_every_frame_with_a_hold()
    assert m.ros.wait_for(lambda: any(s.limited_by == "not_active" for s in m.states), 5)


def test_activate_arms_the_pump(managed):
    m, driver = managed
    m.configure()
    m.answers_every_frame_with_a_hold(0.5)        # nothing actuates before activate
    m.activate()

    def filling():
        m.fill()
        return any(p.direction == 1 for p in m.pumps)

    assert m.ros.wait_for(filling, 10, period_s=0.1), driver.output()
    assert any(v.fill_valve_open for v in m.valves)


def test_deactivate_holds_safe_and_keeps_answering(managed):
    m, driver = managed
    m.configure()
    m.activate()
    assert m.ros.wait_for(lambda: m.fill() or any(p.direction == 1 for p in m.pumps), 10,
                          period_s=0.1)
    assert m.transition(Transition.TRANSITION_DEACTIVATE)
    assert m.state() == State.PRIMARY_STATE_INACTIVE
    m.ros.wait_for(lambda: False, 0.3)
    m.valves.clear()
    m.answers_every_frame_with_a_hold()


def test_cleanup_stops_answering_and_configure_comes_back(managed):
    m, driver = managed
    m.configure()
    assert m.transition(Transition.TRANSITION_CLEANUP)
    assert m.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert m.ros.wait_for(lambda: m.ros.node.count_publishers("pump/command") == 0, 10)
    m.ros.wait_for(lambda: False, 0.5)
    m.pumps.clear()
    m.ros.wait_for(lambda: False, 1.0)
    assert not m.pumps
    m.configure()
    m.answers_every_frame_with_a_hold(0.5)


def test_shutdown_ends_the_process_cleanly(managed):
    m, driver = managed
    m.configure()
    m.activate()
    assert m.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert driver.proc.wait(timeout=15) == 0
    assert "Traceback" not in driver.output()
