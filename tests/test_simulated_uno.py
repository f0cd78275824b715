"""The simulated Uno of the sim backend (vbs_sim.simulated_uno.SimulatedUno): the firmware's
twin between the plant and the driver, as the plant node steps it (vbs_sim.uno_stage.
advance_plant). The twin itself is held equal to the firmware by
tests/test_firmware_conformance.py; here: the board's arithmetic, the first frame, the
autonomy on the plant, and pulses timed to the millisecond through the physics steps."""
import pytest
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile
from vbs_sim.simulated_uno import SimulatedUno, UnoConfig
from vbs_sim.uno_guard import guard_config
from vbs_sim.uno_stage import UnoStage, advance_plant
from vbs_uno.protocol import VALVE_SETTLE_MS, Autonomy, PulseState

from vbs_uno import board

PROFILE = load_profile("standalone_vbs")
QUIET = load_profile("standalone_vbs", overrides={"sensor.transducer.noise_std_v": 0.0})
FRAME_S, PHYSICS_S = 0.1, 0.01


def run_frames(uno: SimulatedUno, plant: Plant, t_s: float, frames: int) -> tuple[float, list]:
    """The plant node's loop: publish (telemetry), then a frame of physics, then sample."""
    out = []
    for _ in range(frames):
        out.append(uno.telemetry_fields(plant))
        advance_plant(plant, uno, t_s, FRAME_S, PHYSICS_S)
        t_s += FRAME_S
        uno.sample(plant, FRAME_S)
    return t_s, out


def test_simulated_uno_quantises_the_pump_voltage_as_the_firmware_does():
    """Every whole millivolt of the pump's range gets the firmware's compare value
    (vbs_uno.board.pump_pwm_for_mv), and the plant gets that compare value's mean voltage."""
    uno = SimulatedUno(UnoConfig(), Plant(PROFILE, initial_depth_m=10.0, seed=1))
    assert isinstance(uno, UnoStage) and uno.publishes_telemetry
    for mv in range(board.PUMP_MV_MIN, board.PUMP_MV_MAX + 1):
        assert uno.command_pump(+1, mv / 1000.0, 0.0), mv
        assert uno.model.pump_pwm == board.pump_pwm_for_mv(mv), mv
        assert uno.actuator_command(0.0).pump_voltage_v == pytest.approx(
            board.pump_voltage_for_pwm(uno.model.pump_pwm), rel=1e-12), mv
    assert uno.command_pump(0, 0.0, 0.0) and uno.actuator_command(0.0).pump_voltage_v == 0.0


@pytest.mark.parametrize("depth_m", [0.0, 30.0, 120.0])
def test_first_frame_carries_the_transducer_reading(depth_m):
    """Before any physics step the first frame has the board ADC's reading of the sensor
    voltage (within one count of eq. 9 inverted: the AVR converter truncates and has 1024
    steps), never 0 counts (the -20 m first depth of issue 11)."""
    plant = Plant(QUIET, initial_depth_m=depth_m, seed=1)
    uno = SimulatedUno(UnoConfig(), plant)
    fields = uno.telemetry_fields(plant)
    expected = board.adc_counts_for_voltage(plant.sensor_voltage_v())
    assert abs(fields["pressure_adc"] - expected) <= 1.0, (fields["pressure_adc"], expected)
    assert fields["pressure_adc_samples"] == board.OVERSAMPLE
    assert fields["seq"] == 0 and fields["autonomy_state"] == Autonomy.HOST


def test_oversampled_reading_at_the_surface_is_the_offset_voltage():
    """The ATmega328P ADC truncates: counts = floor(1024 V / 5 V); with noise dithering the
    mean of 16 samples is 1024 V / 5 - 0.5 (0.5 V offset at zero gauge pressure -> 101.9)."""
    plant = Plant(PROFILE, seed=1)
    uno = SimulatedUno(UnoConfig(), plant)
    p_gauge = plant.state.sea_pressure_pa - PROFILE.sea.atmospheric_pressure_pa
    expected = (0.5 + p_gauge / 0.4e6) * 1024 / 5.0 - 0.5
    means = []
    for _ in range(20):
        uno.sample(plant, 0.1)
        means.append(uno.telemetry_fields(plant)["pressure_adc"])
    # std of one 16-sample mean ~0.18 count (0.41 count noise + quantisation); 20 means
    # average to within 0.15 count (> 3 sigma)
    assert sum(means) / len(means) == pytest.approx(expected, abs=0.15)


def test_refuses_out_of_range_and_drains_with_the_pump_when_the_host_goes_silent():
    plant = Plant(PROFILE, initial_depth_m=30.0, seed=2)
    uno = SimulatedUno(UnoConfig(), plant)
    assert uno.model.guard_config == guard_config(PROFILE)
    assert uno.command_pump(+1, 12.0, 0.0) and uno.command_valves(True, False, 0.0)
    assert not uno.command_pump(+1, 20.0, 0.1) and not uno.command_pump(+1, 5.0, 0.1)
    assert not uno.command_pump(3, 12.0, 0.1)
    assert uno.rejected_commands == 3
    t, frames = run_frames(uno, plant, 0.0, 5)
    assert uno.actuator_command(t).pump_direction == +1, "the valid command still holds"
    t, frames = run_frames(uno, plant, t, 20)            # silent past the 2 s watchdog
    assert uno.failsafe_active and uno.autonomy_state == Autonomy.LINK_LOSS_DRAIN
    cmd = uno.actuator_command(t)
    assert (cmd.pump_direction, cmd.fill_valve_open, cmd.drain_valve_open) == (-1, False, True)
    assert cmd.pump_voltage_v == pytest.approx(board.pump_voltage_for_pwm(
        board.pump_pwm_for_mv(board.PUMP_MV_MAX)))
    assert frames[-1]["net_flow_pulses"] < frames[-4]["net_flow_pulses"]   # draining
    uno.command_valves(False, False, t)                   # the host is back
    assert not uno.failsafe_active and uno.actuator_command(t) == ActuatorCommand()


@pytest.mark.parametrize("ms", [12, 37, 250])
def test_valve_pulse_of_n_ms_lets_n_ms_of_flow_through(ms):
    """At 60 m the fill valve lets ~0.1 kg/s in: the physics steps split at the pulse's
    edges, so the water taken is that of a valve open for exactly N ms (compared with a
    plant stepped by hand to the same edges), not of whole 10 ms steps."""
    depth = 55.0
    plant = Plant(QUIET, initial_depth_m=depth, seed=1)
    uno = SimulatedUno(UnoConfig(), plant)
    t, _ = run_frames(uno, plant, 0.0, 1)
    uno.command_pump(0, 0.0, t)
    assert uno.command_valves(True, False, t, pulse_ms=ms)
    m0 = plant.state.water_mass_kg
    t, frames = run_frames(uno, plant, t, 5)
    gained = plant.state.water_mass_kg - m0
    if ms > FRAME_S * 1000:                     # seen by the next frame (frames[0] is before)
        assert frames[1]["pulse_state"] == PulseState.VALVE
    assert frames[-1]["pulse_state"] == PulseState.NONE
    # the same plant, valve open from the next millisecond for exactly ms, by hand
    ref = Plant(QUIET, initial_depth_m=depth, seed=1)
    advance_plant(ref, _Fixed(ActuatorCommand()), 0.0, FRAME_S + 0.001, PHYSICS_S)
    r0 = ref.state.water_mass_kg
    advance_plant(ref, _Fixed(ActuatorCommand(0.0, 0, True, False)), 0.0, ms / 1000.0,
                  PHYSICS_S)
    expected = ref.state.water_mass_kg - r0
    print(f"valve pulse {ms} ms at {depth:.0f} m: {gained * 1000:.3f} g "
          f"(by hand {expected * 1000:.3f} g)")
    assert gained == pytest.approx(expected, rel=0.01)
    assert gained > 0.0
    # a net count: the pulse's flow pulses are + (fill path open)
    assert frames[-1]["net_flow_pulses"] == frames[-1]["flow_pulses"]


def test_pump_pulse_runs_its_ms_between_valve_settles():
    """U: the drain valve opens on the next millisecond, the pump runs from VALVE_SETTLE_MS
    later for exactly its ms, the valve closes VALVE_SETTLE_MS after; an idle valve command
    sent with it does not cancel it. Probed at every millisecond of plant time."""
    plant = Plant(QUIET, initial_depth_m=20.0, seed=1)
    uno = SimulatedUno(UnoConfig(), plant)
    t, _ = run_frames(uno, plant, 0.0, 1)
    t0_ms = round(t * 1000)
    assert uno.command_pump(-1, 12.0, t, pulse_ms=300)
    assert uno.command_valves(False, False, t)            # the idle valves: pulse goes on
    valve, pump = [], []
    for k in range(1, 500):
        cmd = uno.actuator_command((t0_ms + k) / 1000.0)
        advance_plant(plant, uno, (t0_ms + k) / 1000.0, 0.001, PHYSICS_S)
        valve.append(cmd.drain_valve_open)
        pump.append(cmd.pump_direction == -1)
    first_valve = valve.index(True) + 1                  # [ms] after the command
    first_pump = pump.index(True) + 1
    assert first_valve == 1 and first_pump == 1 + VALVE_SETTLE_MS
    assert sum(pump) == 300 and sum(valve) == 300 + 2 * VALVE_SETTLE_MS
    assert uno.actuator_command((t0_ms + 500) / 1000.0) == ActuatorCommand()


class _Fixed(UnoStage):
    """A stage that holds one command (a hand-stepped reference)."""

    publishes_telemetry = False
    failsafe_active = False
    rejected_commands = 0

    def __init__(self, cmd):
        self.cmd = cmd

    def command_pump(self, *a, **k):
        return False

    def command_valves(self, *a, **k):
        return False

    def actuator_command(self, t_s):
        return self.cmd

    def sample(self, plant, dt_s):
        pass

    def telemetry_fields(self, plant):
        return {}
