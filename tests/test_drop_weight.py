"""The drop weight, without ROS: the plant's buoyancy after a release against eq. 14, the
default weight's size, the profile's refusal of a bad one, the twin's GUARD_DRAIN release
rule, and the driver's release policy through the graph's data path in one process
(tests/driver_rig.py: plant, the Uno twin, the real DriverCore, the depth loop): nothing on
a healthy dive, a release on a dead pump while heavy and on a tank flooding at 60 m.
The firmware's own release (host D and past the release depth) against the twin in simavr:
tests/test_firmware_conformance.py."""
from __future__ import annotations

import subprocess
import sys

import pytest
from driver_rig import run_mission
from vbs_drivers.driver_core import DriverCore
from vbs_drivers.hil_uno import actuator_command_from_pins
from vbs_drivers.nodes import driver_params
from vbs_sim.calibration import Calibration
from vbs_sim.drop_weight import flooded_margin_kg, net_weight_kg
from vbs_sim.parameters import defaults
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile
from vbs_sim.profile_schema import ProfileError
from vbs_sim.tank import BallastTank
from vbs_sim.uno_guard import guard_config
from vbs_uno.firmware_model import FirmwareModel
from vbs_uno.frames import Heartbeat
from vbs_uno.protocol import GUARD_SAMPLE_MS, Autonomy, DropWeight
from vbs_uno.simavr import PinState

PROFILE = load_profile("standalone_vbs")
GUARD = guard_config(PROFILE)
STATED_MARGIN_KG = 1.0        # profile comment: the flooded, released vehicle is >= 1 kg light
DIVE = [(30.0, 60.0), (60.0, 60.0), (0.0, 10.0)]   # default_dive's legs


def test_release_takes_the_weights_mass_and_volume_out_of_eq14():
    rho, dw = PROFILE.sea.density_kgpm3, PROFILE.drop_weight
    plant = Plant(PROFILE, initial_depth_m=30.0)
    before = plant.state.net_buoyancy_kg
    assert before == pytest.approx(0.0, abs=1e-9)            # neutral: trim unchanged
    assert plant.step(0.1, ActuatorCommand(release_drop_weight=True)).drop_weight_released
    s = plant.state
    # eq. 14: dB' = (m_dry - m_dw) + m_w - rho (V_di - V_dw) = dB - (m_dw - rho V_dw)
    analytic = before - (dw.mass_kg - rho * dw.volume_m3)
    assert s.net_buoyancy_kg == pytest.approx(analytic, abs=1e-9)
    assert analytic == pytest.approx(-net_weight_kg(PROFILE)) and analytic < -5.8
    assert s.total_mass_kg == pytest.approx(PROFILE.hull.dry_mass_kg - dw.mass_kg
                                            + s.water_mass_kg, abs=1e-9)
    assert s.drop_weight_release_t_s == pytest.approx(0.0)
    assert not plant.release_drop_weight()                   # irreversible, once
    for _ in range(100):
        plant.step(0.1)
    assert plant.state.heave_velocity_mps < -0.5 and plant.state.depth_m < 29.0   # rises


def test_default_weight_floats_the_vehicle_with_a_flooded_tank_at_the_sensor_depth():
    margin = flooded_margin_kg(PROFILE)
    assert margin >= STATED_MARGIN_KG
    depth = PROFILE.limits.sensor_max_depth_m
    flooded = BallastTank.from_params(PROFILE.tank).max_water_volume_m3 * 1025.0
    plant = Plant(PROFILE, initial_depth_m=depth, initial_water_mass_kg=flooded)
    assert plant.state.net_buoyancy_kg > 4.7                  # heavy, sinking past 150 m
    plant.release_drop_weight()
    assert plant.state.net_buoyancy_kg == pytest.approx(-margin, abs=1e-9)


def test_profile_refuses_a_drop_weight_lighter_than_the_sea(tmp_path):
    with pytest.raises(ProfileError, match=r"drop_weight\.mass_kg = -1\.0 \[kg\] is out of"):
        load_profile("standalone_vbs", {"drop_weight.mass_kg": -1.0})
    bad = tmp_path / "bad.yaml"
    bad.write_text("extends: standalone_vbs\nname: bad\ndrop_weight: {volume_m3: 0.01}\n")
    r = subprocess.run([sys.executable, "-m", "vbs_sim.uno_guard", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "denser than the sea" in lines[0], r.stderr


def test_hil_coupling_lets_the_weight_go_when_the_harness_reports_d4_high():
    line = ("state t_ms=12.0 pwm_ocr=0 pwm_connected=0 pump_duty=0.00000 pump_dir=0 fill=0 "
            "drain=0 led=1 adc0_mv=2200 flow_hz=0.000 pulses_sent=0 resets=0 rx_dropped=0 "
            "tx_lost=0 pump_high_us=0.00 fill_high_us=0.00 drain_high_us=0.00 "
            "adc_conversions=16 drop={drop} pump_on_us=0.00 pump_run_duty=0.00000 "
            "pump_run_dir=0")
    pins = PinState.parse(line.format(drop=1))
    cmd = actuator_command_from_pins(pins, 14.8)
    assert pins.drop_weight and cmd.release_drop_weight
    plant = Plant(PROFILE, initial_depth_m=64.0)
    assert plant.step(0.1, cmd).drop_weight_released
    assert not actuator_command_from_pins(PinState.parse(line.format(drop=0)), 14.8) \
        .release_drop_weight


def _guard_drain_twin(counts_at) -> FirmwareModel:
    """The twin past critical, a live host, flow pulses (the pump moves water), for 24 s."""
    now = {"ms": 0}
    model = FirmwareModel(GUARD, adc=lambda n: [counts_at(now["ms"])] * n)
    model.boot(0)
    for t in range(GUARD_SAMPLE_MS, 3000 + GUARD.release_drain_ms + 1000, GUARD_SAMPLE_MS):
        now["ms"] = t
        model.advance(t)
        model.flow(3, t)
        if t % 500 == 0:
            model.handle(Heartbeat(t // 500), t)
    return model


def test_twin_drops_the_weight_when_its_guard_drain_does_not_make_the_vehicle_rise():
    stuck = _guard_drain_twin(lambda t: GUARD.critical_counts + 2)
    assert stuck.autonomy == Autonomy.GUARD_DRAIN
    assert stuck.release.state == DropWeight.GUARD_DRAIN and stuck.outputs.drop_weight_released
    start = 2000 + GUARD_SAMPLE_MS                            # critical held, then GUARD_DRAIN
    assert start + GUARD.release_drain_ms <= stuck.release.released_ms \
        <= start + GUARD.release_drain_ms + 2 * GUARD_SAMPLE_MS
    # rising (fewer counts) while still past critical: the drain works, no release
    rising = _guard_drain_twin(lambda t: GUARD.critical_counts + 12 - min(10, t // 2000))
    assert rising.autonomy == Autonomy.GUARD_DRAIN and not rising.release.released


def test_driver_does_not_release_on_a_healthy_dive():
    run = run_mission(DIVE, 520.0)
    assert run.reason == "" and run.released_t_s != run.released_t_s   # nan: attached
    assert run.legs_done == 2 and run.max_depth_m <= 60.0
    assert run.min_margin_m > 2.0     # the no_return rule's threshold (0 m) is far away


@pytest.mark.parametrize("fault, duration_s, reason", [
    ({"kind": "pump_failure", "at_depth_m": 15.0}, 120.0, "dead_drain"),
    ({"kind": "fill_valve_stuck_open", "at_depth_m": 59.3}, 260.0, "tank_flooding"),
], ids=["pump_failure_descent", "fill_valve_stuck_open_hold60"])
def test_driver_releases_when_ballast_cannot_bring_the_vehicle_up(fault, duration_s, reason):
    run = run_mission(DIVE, duration_s, [fault])
    print(f"max {run.max_depth_m:.2f} m, {run.reason} at {run.released_t_s:.1f} s")
    assert run.reason == reason and run.released_t_s == run.released_t_s
    assert run.max_depth_m <= 60.0
    assert run.depth_m[-1] < run.max_depth_m - 5.0             # on its way up


def test_operator_release_is_latched_and_carried_by_every_command():
    core = DriverCore(PROFILE, defaults(driver_params.PARAMETERS), Calibration())
    assert core.release_drop_weight() == (True, "released")
    assert core.release_drop_weight() == (True, "already released (operator)")
    cmd, limited, forced = core._allocate(0, 0.0)
    assert cmd.release_drop_weight and forced and limited
