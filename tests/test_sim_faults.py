"""Hardware faults as a public API of the plant (issue 10): each fault acts where the
hardware fails (pump, valves, transducer, tank), the schedule triggers on time and on true
depth, and a bad schedule is refused in one line."""
import pytest
from vbs_sim.faults import (
    ASCENDING,
    Fault,
    PlantFaults,
    load_schedule,
    schedule_from_list,
)
from vbs_sim.parameters import ParameterError
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile

DRAIN = ActuatorCommand(pump_voltage_v=14.0, pump_direction=-1, drain_valve_open=True)
FILL_PUMP = ActuatorCommand(pump_voltage_v=12.0, pump_direction=+1, fill_valve_open=True)


@pytest.fixture(scope="module")
def profile():
    return load_profile("standalone_vbs")


def _plant(profile, depth_m=30.0, *faults, schedule=(), water_kg=None):
    pf = PlantFaults(schedule)
    plant = Plant(profile, initial_depth_m=depth_m, seed=3, faults=pf,
                  initial_water_mass_kg=water_kg)
    for f in faults:
        pf.inject(f)
    return plant, pf


def _run(plant, cmd, seconds, dt=0.01):
    for _ in range(round(seconds / dt)):
        plant.step(dt, cmd)
    return plant.state


def test_no_faults_is_the_plain_plant(profile):
    """An empty fault set changes nothing: the same trajectory as no fault hook at all."""
    a = Plant(profile, initial_depth_m=20.0, seed=1)
    b, _ = _plant(profile, 20.0)
    for cmd in (DRAIN, FILL_PUMP):
        sa, sb = _run(a, cmd, 5.0), _run(b, cmd, 5.0)
        assert sa == sb
    assert a.sensor_adc_counts() == b.sensor_adc_counts()


def test_pump_failure_draws_power_but_moves_no_water(profile):
    ok, _ = _plant(profile, 30.0)
    broken, _ = _plant(profile, 30.0, Fault("pump_failure"))
    m0 = ok.state.water_mass_kg
    s_ok, s_broken = _run(ok, DRAIN, 10.0), _run(broken, DRAIN, 10.0)
    assert m0 - s_ok.water_mass_kg > 0.05, "a working pump drains at 30 m"
    # at 30 m the sea is above the tank air: an open drain valve alone moves nothing out
    assert s_broken.water_mass_kg == pytest.approx(m0, abs=1e-9)
    assert s_broken.pump_power_w > 0.5, "the motor still runs (no-load current)"
    assert s_broken.flow_pulses == 0


@pytest.mark.parametrize("kind, cmd, water_moves", [
    ("fill_valve_stuck_open", ActuatorCommand(), True),         # the sea flows in at 30 m
    ("fill_valve_stuck_closed", FILL_PUMP, False),              # the pump dead-heads
    ("drain_valve_stuck_closed", DRAIN, False),
])
def test_a_stuck_valve_ignores_what_the_uno_drives(profile, kind, cmd, water_moves):
    plant, _ = _plant(profile, 30.0, Fault(kind))
    m0 = plant.state.water_mass_kg
    s = _run(plant, cmd, 5.0)
    moved = abs(s.water_mass_kg - m0)
    assert (moved > 0.05) == water_moves, moved


def test_a_drain_valve_stuck_open_lets_a_fill_out_near_the_surface(profile):
    """Near the surface the tank air is above the sea: an open drain path loses water."""
    plant, _ = _plant(profile, 0.5, Fault("drain_valve_stuck_open"), water_kg=2.0)
    s = _run(plant, ActuatorCommand(), 5.0)
    assert s.water_mass_kg < 2.0 - 0.01


def test_sensor_freeze_gives_bit_identical_readings_while_the_vehicle_moves(profile):
    plant, pf = _plant(profile, 10.0)
    plant.step(0.01, FILL_PUMP)
    pf.inject(Fault("sensor_freeze"))
    plant.step(0.01, FILL_PUMP)                  # the fault starts at the next step
    first = plant.sensor_adc_counts()
    readings = []
    for _ in range(30):
        _run(plant, FILL_PUMP, 1.0)
        readings.append(plant.sensor_adc_counts())
    assert plant.state.depth_m > 12.0, "the vehicle sank meanwhile"
    assert set(readings) == {first}
    pf.clear()
    plant.step(0.01)
    assert plant.sensor_adc_counts() != first, "cleared: the reading follows the depth again"


def test_sensor_bias_reads_deeper_by_its_value(profile):
    quiet = load_profile("standalone_vbs", overrides={"sensor.transducer.noise_std_v": 0.0})
    plant, pf = _plant(quiet, 20.0)
    rho, g = plant.state.water_density_kgpm3, quiet.sea.gravity_mps2
    true_m = plant.transducer.counts_to_depth_m(plant.sensor_adc_counts(), rho, g)
    pf.inject(Fault("sensor_bias", 5.0))
    plant.step(0.01)
    biased_m = plant.transducer.counts_to_depth_m(plant.sensor_adc_counts(), rho, g)
    # one count of the 10-bit ADC is ~0.19 m
    assert biased_m - true_m == pytest.approx(5.0, abs=0.25)


def test_sensor_noise_multiplies_the_noise(profile):
    plant, pf = _plant(profile, 20.0)
    quiet = [plant.sensor_voltage_v() for _ in range(2000)]
    pf.inject(Fault("sensor_noise", 10.0))
    plant.step(0.01)
    loud = [plant.sensor_voltage_v() for _ in range(2000)]

    def std(xs):
        m = sum(xs) / len(xs)
        return (sum((x - m) ** 2 for x in xs) / len(xs)) ** 0.5
    # 2000 samples: the std estimate is within ~5 %
    assert std(loud) / std(quiet) == pytest.approx(10.0, rel=0.15)


def test_a_leak_fills_the_tank_past_the_flow_sensor(profile):
    plant, _ = _plant(profile, 30.0, Fault("leak", 0.01))
    m0 = plant.state.water_mass_kg
    s = _run(plant, ActuatorCommand(), 10.0)
    assert s.water_mass_kg - m0 == pytest.approx(0.1, rel=1e-3)
    assert s.flow_pulses == 0, "the leak bypasses the hall sensor"


def test_a_timed_fault_ends_and_clear_ends_all(profile):
    plant, pf = _plant(profile, 30.0, Fault("pump_failure", duration_s=2.0),
                       Fault("leak", 0.005))
    plant.step(0.01)
    assert pf.pump_failed and pf.leak_kgps == 0.005
    _run(plant, ActuatorCommand(), 2.0)
    assert not pf.pump_failed and pf.leak_kgps == 0.005
    pf.clear()
    plant.step(0.01)
    assert pf.active == [] and pf.leak_kgps == 0.0
    events = [text for _, text in pf.drain_events()]
    assert events == ["fault pump_failure for 2 s injected", "fault leak 0.005 kg/s injected",
                      "fault pump_failure ended", "fault leak cleared"]


def test_schedule_triggers_on_time_and_on_true_depth(profile):
    schedule = schedule_from_list([
        {"kind": "link_loss", "at_s": 1.0, "duration_s": 0.5},
        {"kind": "sensor_freeze", "at_depth_m": 12.0, "delay_s": 1.0},
        {"kind": "leak", "value": 0.001, "at_depth_m": 11.0, "direction": ASCENDING},
    ])
    plant, pf = _plant(profile, 10.0, schedule=schedule)
    seen = {}
    cmd = FILL_PUMP
    while plant.state.t_s < 200.0 and "leak" not in seen:
        if plant.state.depth_m > 13.0:
            cmd = DRAIN
        plant.step(0.01, cmd)
        for a in pf.active:
            seen.setdefault(a.fault.kind, (a.since_s, plant.state.depth_m))
    assert seen["link_loss"][0] == pytest.approx(1.0, abs=0.011)
    t_freeze, _ = seen["sensor_freeze"]
    assert "leak" in seen and seen["leak"][1] <= 11.0 + 0.01
    assert t_freeze > 1.0 and seen["leak"][0] > t_freeze
    assert not pf.link_lost, "the link came back after its 0.5 s"


@pytest.mark.parametrize("items, words", [
    ([{"kind": "pump_fail", "at_s": 3}], ["fault 1", "kind = 'pump_fail'", "pump_failure"]),
    ([{"kind": "leak", "value": 5.0, "at_s": 3}], ["fault 1", "leak", "value = 5.0", "[kg/s]",
                                                    "[0.0, 1.0]"]),
    ([{"kind": "leak", "value": 0.01}], ["fault 1", "exactly one trigger"]),
    ([{"kind": "pump_failure", "at_s": 1}, {"kind": "pump_failure", "at_s": 1,
                                            "at_depth_m": 3}], ["fault 2", "exactly one"]),
    ([{"kind": "pump_failure", "at_s": 1, "when": 3}], ["fault 1", "unknown", "when"]),
    ([{"kind": "pump_failure", "value": 2, "at_s": 1}], ["fault 1", "takes no value"]),
    ([{"kind": "clear", "at_s": 1}], ["fault 1", "kind = 'clear'"]),
    ("pump", ["expected a list"]),
])
def test_a_bad_schedule_is_refused_in_one_line(items, words):
    with pytest.raises(ParameterError) as err:
        schedule_from_list(items)
    message = str(err.value)
    assert "\n" not in message and all(w in message for w in words), message


def test_a_schedule_file_names_itself_in_its_errors(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("faults:\n  - {kind: leak, value: -1, at_s: 2}\n")
    with pytest.raises(ParameterError, match=f"^{path}: fault 1: leak value = -1"):
        load_schedule(path)
    path.write_text("legs: []\n")
    assert load_schedule(path) == ()
