"""The plant node (issue 4); the simulated Uno it runs: tests/test_simulated_uno.py."""
import re
import sys

import pytest
from rosgraph_msgs.msg import Clock
from vbs_drivers.failsafes import FailsafeConfig
from vbs_sim.nodes import plant_params
from vbs_sim.parameters import defaults

from vbs_interfaces.msg import UnoTelemetry
from vbs_sim import topics
from vbs_uno import board

PLANT = "vbs_sim.nodes.plant_node"


@pytest.mark.ros
def test_invalid_parameter_stops_the_node_naming_it(start_python):
    node = start_python("-m", PLANT, "--ros-args", "-p", "telemetry_rate_hz:=500.0")
    assert node.proc.wait(timeout=30) != 0
    assert "telemetry_rate_hz" in node.output()


@pytest.mark.ros
def test_sim_time_clock_and_telemetry_agree(ros, start_python):
    clock = ros.collect(Clock, topics.CLOCK)
    telemetry = ros.collect(UnoTelemetry, f"/t1/{topics.UNO_TELEMETRY}")
    node = start_python("-m", PLANT, "--ros-args", "-r", "__ns:=/t1", "-p", "publish_clock:=true",
                        "-p", "real_time_factor:=20.0", "-p", "seed:=3")
    assert ros.wait_for(lambda: len(telemetry) >= 40, 30), node.output()
    t_clock = [c.clock.sec + c.clock.nanosec * 1e-9 for c in list(clock)]
    assert all(b >= a for a, b in zip(t_clock, t_clock[1:], strict=False))
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in list(telemetry)]
    # frames sit on the 0.1 s grid of simulated time (no rounding drift over the run);
    # a slow test reader may miss frames (keep-last QoS), so gaps are multiples of 0.1 s
    assert all(abs(t * 10 - round(t * 10)) < 1e-6 for t in stamps), stamps
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    assert all(m.pressure_adc_samples == board.OVERSAMPLE for m in telemetry)
    # the first frame has a reading (the simulated Uno samples before it publishes)
    assert all(m.pressure_adc > 90 for m in telemetry)
    # no driver: the simulated firmware's watchdog takes over after 2 s of simulated time;
    # at the surface it holds (nothing to drain)
    late = [m for m in list(telemetry) if m.uno_time_ms > 2500]
    assert late and all(m.failsafe_active and m.autonomy_state == UnoTelemetry.AUTONOMY_SAFE_HOLD
                        and not m.drain_valve_open for m in late)


@pytest.mark.ros
def test_lockstep_plant_waits_for_the_answer_to_each_frame(start_python):
    """Each telemetry frame stamped t is answered by pump+valve commands stamped t; the
    plant steps on as soon as the answer arrives, and not before it or the lockstep
    timeout. A stand-in driver answers every frame for 2.5 s, then none for 2.5 s."""
    ns, timeout_s, window_s = "/t2", 1.0, 2.5
    plant = start_python("-m", PLANT, "--ros-args", "-r", f"__ns:={ns}",
                         "-p", "publish_clock:=true", "-p", "lockstep:=true",
                         "-p", f"lockstep_timeout_s:={timeout_s}", name="plant")
    peer = start_python("tests/peers/lockstep_peer.py", ns, str(window_s), str(window_s),
                        str(timeout_s), name="lockstep_peer")
    assert peer.proc.wait(timeout=90) == 0, peer.output() + plant.output()
    answered, unanswered = map(int, re.search(r"answered (\d+) unanswered (\d+)",
                                              peer.output()).groups())
    # unanswered: one frame per timeout at most (+1 for the window edges), whatever the load
    assert unanswered <= window_s / timeout_s + 1, (answered, unanswered)
    # answered: the plant steps on the answer, not the timeout: at least 3x the frames a
    # timeout-paced plant would give (hundreds are typical)
    assert answered >= 3 * window_s / timeout_s, (answered, unanswered)


def test_a_lost_lockstep_answer_pauses_the_telemetry_well_below_the_drivers_stale_limit():
    """In lockstep a lost answer (a DDS sample dropped while a respawned node is discovered)
    holds the plant, and with it the telemetry, for lockstep_timeout_s of wall time. At 2 s
    it equalled the driver's depth_stale_s: a controller respawn in the suite's supervision
    test latched depth_stale, the vehicle surfaced and the re-sent goal timed out there
    (fresh clone, 2026-12-22). Half the driver's limit at most."""
    lockstep_s = defaults(plant_params.PARAMETERS)["lockstep_timeout_s"]
    assert lockstep_s <= 0.5 * FailsafeConfig().depth_stale_s


def test_plant_node_module_has_no_physics_of_its_own():
    """The node adapts vbs_sim.plant.Plant; no heave/tank formula in the node."""
    source = (sys.modules.get(PLANT) or __import__(PLANT, fromlist=["x"])).__file__
    text = open(source).read()
    for symbol in ("drag_coefficient", "displaced_volume", "9.81", "1025"):
        assert symbol not in text
