"""Recovery after a driver respawn, against the plant node's Uno twin (protocol 2): the
driver is killed (SIGKILL) while the plant keeps running, the Uno's watchdog starts its own
link-loss drain, a new driver process starts: its tank water is initial_water_mass_kg + the
Uno's signed net count (= the plant's true water, within a few pulses), it reports the Uno's
autonomy state, and it carries the Uno's drain on until a controller commands."""
from __future__ import annotations

import os
import signal

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from driver_peers import start_driver  # noqa: E402

from vbs_interfaces.msg import ActuatorState, BallastCommand, PumpCommand, TankState  # noqa: E402

PULSE_KG = 1.0e-3 / 450.0 * 1025.0


def test_a_respawned_driver_recovers_the_tank_and_carries_on_the_unos_drain(
        ros, start_python, tmp_path):
    plant = start_python("-m", "vbs_sim.nodes.plant_node", "--ros-args",
                         "-p", "initial_depth_m:=20.0", "-p", "initial_water_mass_kg:=2.5",
                         "-p", "seed:=4", name="plant")
    first = start_driver(start_python, tmp_path, name="driver_first")
    truth = ros.collect(TankState, "plant/tank")
    tanks = ros.collect(TankState, "tank")
    states = ros.collect(ActuatorState, "actuators/state")
    pumps = ros.collect(PumpCommand, "pump/command")
    ballast = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
    assert ros.wait_for(lambda: ballast.get_subscription_count() > 0 and len(truth) > 5, 30), \
        plant.output()
    # a controller fills 0.3 kg (TARGET_MASS), then the driver dies
    for _ in range(80):
        m = BallastCommand(mode=BallastCommand.MODE_TARGET_MASS, target_water_mass_kg=2.8,
                           source="/test_harness")
        m.header.stamp = ros.node.get_clock().now().to_msg()
        ballast.publish(m)
        ros.wait_for(lambda: False, 0.1)
        if truth[-1].water_mass_kg > 2.75:
            break
    assert truth[-1].water_mass_kg > 2.7, first.output()
    os.killpg(first.proc.pid, signal.SIGKILL)
    first.proc.wait()
    # the Uno's watchdog (2 s) starts its link-loss drain: the true water goes down
    at_kill = truth[-1].water_mass_kg
    assert ros.wait_for(lambda: truth[-1].water_mass_kg < at_kill - 0.05, 15), plant.output()
    states.clear()
    tanks.clear()
    pumps.clear()
    second = start_driver(start_python, tmp_path, name="driver_second")
    assert ros.wait_for(lambda: len(tanks) >= 3 and len(states) >= 3, 20), second.output()
    def truth_at(msg):     # the plant's tank of the frame the driver's estimate is of
        same = [t for t in truth if t.header.stamp == msg.header.stamp]
        assert same, "no plant/tank with the estimate's stamp"
        return same[-1].water_mass_kg

    first_true = truth_at(tanks[0])
    print(f"respawned driver: {tanks[0].water_mass_kg:.4f} kg, plant {first_true:.4f} kg "
          f"(the Uno's drain moved {at_kill - first_true:.4f} kg meanwhile)")
    # the water from the Uno's signed count: the plant's truth within a few pulses (2.3 g
    # each: the flow sensor's sub-pulse remainder and its 5 % error over ~0.5 kg moved)
    assert tanks[0].water_mass_kg == pytest.approx(first_true, abs=0.012)
    # the Uno's state at the respawn: LINK_LOSS_DRAIN (1) in the first frame the new driver
    # read (its reply ends the Uno's drain, so later frames say HOST; that first
    # actuators/state may go out before this test's subscription has matched the new
    # publisher, so the driver's own report of it is what is judged)
    assert second.wait_for_output("the Uno is draining by itself (autonomy 1)", 10), \
        second.output()
    # no controller yet: the driver goes on draining (the Uno handed over to it)
    assert ros.wait_for(lambda: sum(p.direction == -1 for p in pumps) >= 5, 10)
    assert any(s.limited_by == "uno_autonomy_drain" for s in states)
    # the estimate keeps tracking the plant while the driver drains
    ros.wait_for(lambda: False, 2.0)
    assert tanks[-1].water_mass_kg == pytest.approx(truth_at(tanks[-1]), abs=0.012)
    assert "Traceback" not in second.output()
