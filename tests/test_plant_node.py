"""The plant node and the Uno stage it simulates for the sim backend (issue 4)."""
import re
import sys

import pytest
from rosgraph_msgs.msg import Clock
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile
from vbs_sim.simulated_uno import SimulatedUno, UnoConfig
from vbs_sim.uno_stage import UnoStage

from vbs_interfaces.msg import UnoTelemetry
from vbs_sim import topics
from vbs_uno import board

PLANT = "vbs_sim.nodes.plant_node"


def test_simulated_uno_quantises_the_pump_voltage_as_the_firmware_does():
    """Every whole millivolt of the pump's range gets the firmware's compare value
    (vbs_uno.board.pump_pwm_for_mv), and the plant gets that compare value's mean voltage."""
    uno = SimulatedUno(UnoConfig())
    assert isinstance(uno, UnoStage) and uno.publishes_telemetry
    for mv in range(board.PUMP_MV_MIN, board.PUMP_MV_MAX + 1):
        assert uno.command_pump(+1, mv / 1000.0, 0.0), mv
        assert uno.pwm == board.pump_pwm_for_mv(mv), mv
        # volts (duty x 14.8) here, millivolts (duty x 14800 / 1000) there: float rounding
        assert uno.actuator_command(0.0).pump_voltage_v == pytest.approx(
            board.pump_voltage_for_pwm(uno.pwm), rel=1e-12), mv
    assert uno.command_pump(0, 0.0, 0.0) and uno.actuator_command(0.0).pump_voltage_v == 0.0
    # the volts form of the firmware's rounding agrees with it for every whole millivolt
    # from 0 to the supply (no exact half step exists at 14.8 V)
    supply_v = board.PUMP_SUPPLY_MV / 1000.0
    assert all(board.pump_pwm_for_voltage(mv / 1000.0, supply_v) == board.pump_pwm_for_mv(mv)
               for mv in range(board.PUMP_SUPPLY_MV + 1))


@pytest.mark.parametrize("depth_m", [0.0, 30.0, 120.0])
def test_simulated_uno_reads_the_transducer_as_the_board_adc_does(depth_m):
    """A noise-free transducer: each frame's oversampled mean is within one count of eq. 9's
    counts for the sensor voltage (board.adc_counts_for_voltage), the tolerance of the
    firmware test (the AVR converter truncates, and it has 1024 steps, eq. 9 1023)."""
    profile = load_profile("standalone_vbs", overrides={"sensor.transducer.noise_std_v": 0.0})
    plant = Plant(profile, initial_depth_m=depth_m, seed=1)
    uno = SimulatedUno(UnoConfig())
    uno.sample(plant, 0.1)
    expected = board.adc_counts_for_voltage(plant.sensor_voltage_v())
    assert abs(uno.adc_mean - expected) <= 1.0, (uno.adc_mean, expected)
    fields = uno.telemetry_fields(plant)
    assert fields["pressure_adc"] == uno.adc_mean
    assert fields["pressure_adc_samples"] == board.OVERSAMPLE


def test_simulated_uno_refuses_out_of_range_pump_and_fails_safe_when_silent():
    uno = SimulatedUno(UnoConfig())
    assert uno.command_pump(+1, 12.0, 0.0)
    assert not uno.command_pump(+1, 20.0, 0.1) and not uno.command_pump(+1, 5.0, 0.1)
    assert not uno.command_pump(3, 12.0, 0.1)
    assert uno.rejected_commands == 3
    assert uno.actuator_command(0.5).pump_direction == +1, "the valid command still holds"
    cmd = uno.actuator_command(0.1 + UnoConfig().watchdog_s + 0.01)
    assert uno.failsafe_active
    assert (cmd.pump_direction, cmd.fill_valve_open, cmd.drain_valve_open) == (0, False, True)
    uno.command_valves(True, False, 3.0)
    assert not uno.failsafe_active, "a valid command clears the failsafe"


def test_oversampled_reading_at_the_surface_is_the_offset_voltage():
    """The ATmega328P ADC truncates: counts = floor(1024 V / 5 V); with noise dithering the
    mean of 16 samples is 1024 V / 5 - 0.5 (0.5 V offset at zero gauge pressure -> 101.9)."""
    plant = Plant(load_profile("standalone_vbs"), seed=1)
    uno = SimulatedUno(UnoConfig())
    p_gauge = plant.state.sea_pressure_pa - 101325.0
    expected = (0.5 + p_gauge / 0.4e6) * 1024 / 5.0 - 0.5
    means = []
    for _ in range(20):
        uno.sample(plant, 0.1)
        means.append(uno.adc_mean)
    # std of one 16-sample mean ~0.18 count (0.41 count noise + quantisation); 20 means
    # average to within 0.15 count (> 3 sigma)
    assert sum(means) / len(means) == pytest.approx(expected, abs=0.15)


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
    # no driver: the simulated firmware watchdog takes over after 2 s of simulated time
    late = [m for m in list(telemetry) if m.uno_time_ms > 2500]
    assert late and all(m.failsafe_active and m.drain_valve_open for m in late)


@pytest.mark.ros
def test_lockstep_plant_waits_for_the_answer_to_each_frame(start_python):
    """Each telemetry frame stamped t is answered by pump+valve commands stamped t; the
    plant steps on as soon as the answer arrives, and not before it or the lockstep
    timeout. A stand-in driver answers every frame for 4 s, then none for 4 s."""
    ns, timeout_s, window_s = "/t2", 2.0, 4.0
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


def test_plant_node_module_has_no_physics_of_its_own():
    """The node adapts vbs_sim.plant.Plant; no heave/tank formula in the node."""
    source = (sys.modules.get(PLANT) or __import__(PLANT, fromlist=["x"])).__file__
    text = open(source).read()
    for symbol in ("drag_coefficient", "displaced_volume", "9.81", "1025"):
        assert symbol not in text
