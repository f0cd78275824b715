"""Hardware in the loop without hardware (issue 5): the whole graph with the compiled Uno
firmware in simavr between the driver (serial backend, over the harness pty) and the plant
(vbs_drivers.nodes.hil_plant_node), a short mission in real time through the launcher, then
the recorded MCAP read back with rosbags. Plus the HIL Uno stage's pin mapping, and the harness
property it relies on (flow-rate updates every frame lose no pulses)."""
from __future__ import annotations

import bisect
import json
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from vbs_bringup.launcher import HIL_PTY_LINK
from vbs_bringup.mission import load_mission
from vbs_drivers.hil_uno import (
    BridgeConfig,
    HilUno,
    PinTimer,
    RealTimeMonitor,
    actuator_command_from_pins,
    adc_input_v,
    flow_pulse_rate_hz,
)
from vbs_drivers.nodes import hil_plant_params
from vbs_drivers.nodes.driver_params import PARAMETERS as DRIVER_PARAMETERS
from vbs_sim.nodes import plant_params
from vbs_sim.parameters import defaults
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile
from vbs_sim.sensors import M3_PER_LITRE, PA_PER_MPA, depth_per_count_m
from vbs_sim.uno_stage import UnoStage, advance_plant
from vbs_uno.codec import encode
from vbs_uno.frames import ValvePulse
from vbs_uno.simavr import PinState

from vbs_sim import topics
from vbs_uno import board, protocol, simavr
from vbs_uno import frames as protocol_frames

ROOT = Path(__file__).resolve().parents[1]
NS = topics.DEFAULT_NAMESPACE
MISSION = "hil_short"
RUN_TIMEOUT_S = 180.0      # [s, wall] the mission takes ~35 s in real time; generous for load
PROFILE = load_profile("standalone_vbs")
SUPPLY_V = board.PUMP_SUPPLY_MV / 1000.0


def _pins(**kw) -> PinState:
    base = dict(t_ms=0.0, pwm_ocr=0, pwm_connected=False, pump_duty=0.0, pump_dir_high=False,
                fill_open=False, drain_open=False, led=False, adc0_mv=0, flow_hz=0.0,
                pulses_sent=0, resets=0, rx_dropped=0, tx_lost=0)
    return PinState(**{**base, **kw})


# --- the HIL Uno stage's mapping (no emulator) ----------------------------------------------
def test_hil_uno_is_an_uno_stage_that_leaves_telemetry_to_the_firmware():
    assert issubclass(HilUno, UnoStage) and not HilUno.__abstractmethods__
    # the driver reads the firmware's frames (and its refusal count) over the serial port
    assert HilUno.publishes_telemetry is False and HilUno.rejected_commands == -1


def test_pump_pins_map_to_voltage_and_direction():
    duty = (board.pump_pwm_for_mv(12000) + 1) / (board.PWM_TOP + 1)   # fast PWM duty
    run = dict(pump_duty=duty, pump_run_duty=duty)
    fill = actuator_command_from_pins(
        _pins(**run, pump_dir_high=True, pump_run_dir_high=True, fill_open=True), SUPPLY_V)
    assert fill.pump_direction == 1 and fill.fill_valve_open and not fill.drain_valve_open
    # the firmware's PWM step is 1/256 of the supply: within half a step of 12 V
    assert fill.pump_voltage_v == pytest.approx(12.0, abs=SUPPLY_V / 256 / 2)
    drain = actuator_command_from_pins(_pins(**run, drain_open=True), SUPPLY_V)
    assert drain.pump_direction == -1 and drain.drain_valve_open
    # direction relay energised but no PWM: the pump is off, whatever D7 says
    off = actuator_command_from_pins(_pins(pump_dir_high=True, pump_run_duty=duty), SUPPLY_V)
    assert (off.pump_direction, off.pump_voltage_v) == (0, 0.0)
    # a run that ended before the look, but owed to the plant: the run's voltage and D7
    owed = actuator_command_from_pins(_pins(pump_run_duty=duty, pump_run_dir_high=True),
                                      SUPPLY_V, pump_on=True)
    assert owed.pump_direction == 1 and owed.pump_voltage_v == fill.pump_voltage_v
    # no run yet: nothing to owe
    none = actuator_command_from_pins(_pins(), SUPPLY_V, pump_on=True)
    assert (none.pump_direction, none.pump_voltage_v) == (0, 0.0)


def test_flow_pulse_rate_from_volume_moved_and_stall():
    cfg = BridgeConfig.from_profile(PROFILE)
    ppl = PROFILE.sensor.flow.pulses_per_litre
    litre_per_s = 4.5 / 60.0                      # the paper's pump at 12 V, 4.5 L/min
    dt = 0.1
    volume = litre_per_s * dt * M3_PER_LITRE
    assert flow_pulse_rate_hz(+volume, dt, cfg) == pytest.approx(litre_per_s * ppl, rel=1e-12)
    assert flow_pulse_rate_hz(-volume, dt, cfg) == pytest.approx(litre_per_s * ppl, rel=1e-12)
    stalled = BridgeConfig(pulses_per_m3=cfg.pulses_per_m3, min_flow_m3ps=2 * volume / dt)
    assert flow_pulse_rate_hz(volume, dt, stalled) == 0.0
    assert flow_pulse_rate_hz(volume, 0.0, cfg) == 0.0


def test_adc_input_clipped_to_the_converter_range():
    cfg = BridgeConfig.from_profile(PROFILE)
    assert adc_input_v(-0.2, cfg) == 0.0
    assert adc_input_v(7.0, cfg) == board.ADC_REFERENCE_MV / 1000.0
    assert adc_input_v(1.234, cfg) == 1.234


def test_pin_timer_gives_the_plant_each_pulse_whole():
    """Plant steps of 10 ms; the pin's exact high time from the harness counter, and never
    more: a pin seen high is on for the time its counter has shown, not for the frame."""
    timer = PinTimer()
    timer.update(5.0)                    # first look: counts from here
    assert not timer.command(0.00)
    # a 12 ms pulse entirely between two steps: owed after, the step ends when it is paid
    timer.update(5.012)
    assert timer.command(0.01) and timer.next_event_s(0.01) == pytest.approx(0.022)
    assert not timer.command(0.022) and timer.owed_s == pytest.approx(0.0)
    # a long opening seen high with 20 ms counted so far: on for those 20 ms, not on and on
    timer.update(5.032)
    assert timer.command(0.03) and timer.next_event_s(0.03) == pytest.approx(0.05)
    assert not timer.command(0.05)
    timer.update(5.052)                   # still high, 20 ms more by the next look
    assert timer.command(0.06) and timer.next_event_s(0.06) == pytest.approx(0.08)
    timer.update(5.056)                  # it closed 4 ms after that look
    assert timer.command(0.08) and timer.next_event_s(0.08) == pytest.approx(0.084)
    assert not timer.command(0.084)
    assert timer.applied_s == pytest.approx(0.012 + 0.044)
    # a 15 ms pulse seen high at its start (counter 1 ms): the plant has 15 ms, nothing is
    # owed or owing after it, so the next 12 ms pulse gets its 12 ms
    timer.update(5.057)
    assert timer.command(0.09) and timer.next_event_s(0.09) == pytest.approx(0.091)
    assert not timer.command(0.091)
    timer.update(5.071)
    assert timer.command(0.10) and timer.next_event_s(0.10) == pytest.approx(0.114)
    assert not timer.command(0.114) and timer.owed_s == pytest.approx(0.0)
    timer.update(5.083)
    assert timer.command(0.12) and timer.next_event_s(0.12) == pytest.approx(0.132)
    assert timer.applied_s + timer.owed_s == pytest.approx(0.012 + 0.044 + 0.015 + 0.012)


@pytest.mark.firmware
def test_hil_stage_gives_the_plant_a_12_ms_valve_pulse_whole(avr_toolchain):
    """The compiled firmware's 12 ms fill pulse at 55 m (both edges inside one 10 ms
    emulator step) lets the plant take the water of 12 ms, as a hand-stepped plant does."""
    quiet = load_profile("standalone_vbs", overrides={"sensor.transducer.noise_std_v": 0.0})
    depth = 55.0
    with simavr.SimavrBoard(build_first=False) as emu:
        port = emu.open_serial(0.0)
        plant = Plant(quiet, initial_depth_m=depth, seed=1)
        uno = HilUno(emu, BridgeConfig.from_profile(quiet), time.monotonic)
        t = 0.0
        for k in range(40):                     # boot, then the pulse at 200 ms
            if k == 20:
                port.write(encode(ValvePulse(1, +1, 12)))
            emu.step(10.0)
            if k == 20:
                m0 = plant.state.water_mass_kg
            advance_plant(plant, uno, t, 0.01, 0.01)
            t += 0.01
            uno.sample(plant, 0.01)
        gained = plant.state.water_mass_kg - m0
        assert uno.fill.total_s == pytest.approx(0.012, abs=1e-5)
    ref = Plant(quiet, initial_depth_m=depth, seed=1)
    ref.step(0.21, ActuatorCommand())
    r0 = ref.state.water_mass_kg
    ref.step(0.012, ActuatorCommand(0.0, 0, True, False))
    expected = ref.state.water_mass_kg - r0
    print(f"HIL 12 ms valve pulse at {depth:.0f} m: plant took {gained * 1000:.3f} g "
          f"(by hand {expected * 1000:.3f} g)")
    assert gained == pytest.approx(expected, rel=0.02)


@pytest.mark.firmware
@pytest.mark.parametrize("first_mv, second_mv", [(14000, 9000), (9000, 14000)])
def test_hil_stage_gives_each_timed_pump_pulse_its_own_voltage_and_length(
        avr_toolchain, first_mv, second_mv):
    """Two timed drain pump pulses at 30 m at different voltages, the plant looked at once a
    100 ms frame (as the HIL plant node does): the first (300 ms) is seen running, the second
    (80 ms, inside one frame) never is. Each moves the water a hand-stepped plant moves with
    the energy a hand-stepped plant takes with its own voltage and length. The stage used to
    give an unseen pulse the voltage of the last run it saw and its high time / that run's
    duty as its length (9 V for 80 ms became 14 V for 52 ms: the same water, the pump curve's
    flow being about proportional to the voltage, but 1.5x the pump's energy)."""
    quiet = load_profile("standalone_vbs", overrides={"sensor.transducer.noise_std_v": 0.0})
    depth, settle_s = 59.5, protocol.VALVE_SETTLE_MS / 1000.0
    pulses = {8: (first_mv, 300), 20: (second_mv, 80)}      # frame -> (mV, ms)
    moved, used, runs = {}, {}, {}
    with simavr.SimavrBoard(build_first=False) as emu:
        port = emu.open_serial(0.0)
        plant = PumpLoggingPlant(quiet, initial_depth_m=depth, seed=1)
        uno = HilUno(emu, BridgeConfig.from_profile(quiet), time.monotonic)
        t, m0, e0 = 0.0, None, None
        for k in range(32):
            if k in (14, 26):                       # both pulses long over
                moved[k] = plant.state.water_mass_kg - m0
                used[k] = plant.state.pump_energy_j - e0
                runs[k] = plant.pump_log
            if k in pulses:
                plant.pump_log = []
            if k in pulses:                         # sent 60 ms into the frame: the second
                mv, ms = pulses[k]                  # pulse's pump runs 10-90 ms into the next
                m0, e0 = plant.state.water_mass_kg, plant.state.pump_energy_j
                emu.step(60.0)
                port.write(encode(protocol_frames.PumpPulse(k, -1, mv, ms)))
                emu.step(40.0)
            else:
                emu.step(100.0)
            advance_plant(plant, uno, t, 0.1, 0.01)
            t += 0.1
            uno.sample(plant, 0.1)
    for k, (mv, ms) in pulses.items():
        ref = Plant(quiet, initial_depth_m=depth, seed=1)
        r0 = ref.state.water_mass_kg
        valve = ActuatorCommand(0.0, 0, False, True)
        ref.step(settle_s, valve)
        ref.step(ms / 1000.0, replace(valve, pump_voltage_v=pump_volts(mv), pump_direction=-1))
        ref.step(settle_s, valve)
        expected, energy = ref.state.water_mass_kg - r0, ref.state.pump_energy_j
        got, got_energy = moved[k + 6], used[k + 6]
        print(f"{mv / 1000:.0f} V {ms} ms at {depth:.0f} m: plant moved {got * 1000:.2f} g "
              f"with {got_energy:.3f} J (by hand {expected * 1000:.2f} g, {energy:.3f} J)")
        on_s = sum(dt for dt, _, _ in runs[k + 6])
        mean_v = sum(dt * v for dt, v, _ in runs[k + 6]) / on_s
        print(f"  the plant's pump: {on_s * 1000:.1f} ms at {mean_v:.2f} V")
        assert {d for _, _, d in runs[k + 6]} == {-1}
        assert on_s == pytest.approx(ms / 1000.0, abs=0.002)       # the 1 ms tick, twice
        assert mean_v == pytest.approx(pump_volts(mv), abs=SUPPLY_V / 256)
        assert expected < -0.5e-3 and energy > 0.0
        assert got == pytest.approx(expected, rel=0.02)
        assert got_energy == pytest.approx(energy, rel=0.02)


class PumpLoggingPlant(Plant):
    """A plant that logs its pump's steps: (dt [s], voltage [V], direction)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.pump_log = []

    def step(self, dt_s, cmd):
        if cmd.pump_direction:
            self.pump_log.append((dt_s, cmd.pump_voltage_v, cmd.pump_direction))
        return super().step(dt_s, cmd)


def pump_volts(mv: int) -> float:
    """[V] the mean voltage the firmware's PWM gives for a commanded mV."""
    return board.pump_voltage_for_pwm(board.pump_pwm_for_mv(mv))


def test_realtime_monitor_ratio_and_worst_window():
    mon = RealTimeMonitor(window_s=2.0)
    for k in range(41):            # 0..4 s wall; sim at full speed, then half speed for 2 s
        wall = 0.1 * k
        sim = wall if wall <= 2.0 else 2.0 + 0.5 * (wall - 2.0)
        mon.add(wall, sim)
    assert mon.ratio == pytest.approx(3.0 / 4.0)
    assert mon.window_ratio == pytest.approx(0.5)
    assert mon.min_window_ratio == pytest.approx(0.5)


# --- the real firmware --------------------------------------------------------------------
@pytest.fixture(scope="module")
def avr_toolchain() -> tuple[Path, Path]:
    """The AVR toolchain and libsimavr from the project's own script (skip only if it cannot
    be installed), then firmware + harness built."""
    result = subprocess.run([str(ROOT / "scripts" / "setup_avr.sh")], capture_output=True,
                            text=True, timeout=600)
    if result.returncode != 0:
        pytest.skip("AVR toolchain could not be installed by scripts/setup_avr.sh:\n"
                    f"{(result.stdout + result.stderr)[-1500:]}")
    return simavr.build()


@pytest.mark.firmware
def test_flow_rate_updated_every_frame_loses_no_pulses(avr_toolchain):
    """The bridge sets the D2 pulse rate every plant frame (100 ms); the harness must keep the
    square wave's phase, or rates whose half period is near the frame lose most pulses."""
    rates_hz = [33.75, 30.0, 5.0, 3.0, 12.5, 0.0, 20.0, 7.0, 4.0, 2.0]
    with simavr.SimavrBoard(build_first=False) as emu:
        emu.run()
        start = emu.pin_state()
        expected, t_prev, r_prev = 0.0, None, 0.0
        for rate in rates_hz * 3:
            emu.set_flow_rate_hz(rate)
            t = emu.pin_state().t_ms
            if t_prev is not None:
                expected += r_prev * (t - t_prev) / 1000.0
            t_prev, r_prev = t, rate
            time.sleep(0.1)
        emu.set_flow_rate_hz(0.0)
        end = emu.pin_state()
        expected += r_prev * (end.t_ms - t_prev) / 1000.0
    sent = end.pulses_sent - start.pulses_sent
    # each start from 0 Hz may add half a pulse (the wave starts high); 3 starts here, so
    # within 2 pulses + 2 % (the rates sampled between commands); a phase reset per update
    # loses ~20 % here
    assert abs(sent - expected) <= 2 + 0.02 * expected, (sent, expected)


@dataclass
class HilRun:
    code: int
    log: str
    run_dir: Path
    wall_s: float
    result: dict
    series: dict


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


@pytest.fixture(scope="module")
def hil_run(avr_toolchain, tmp_path_factory) -> HilRun:
    from conftest import NodeProcess

    tmp = tmp_path_factory.mktemp("hil")
    proc = NodeProcess([sys.executable, "-m", "vbs_bringup.launcher", "--backend", "hil",
                        "--mission", MISSION, "--runs-dir", str(tmp), "--run-name", "hil",
                        "--no-summary"], tmp / "launch.log")
    t0 = time.monotonic()
    try:
        proc.proc.wait(timeout=RUN_TIMEOUT_S)
    finally:
        code = proc.stop()
    wall_s = time.monotonic() - t0
    run_dir = tmp / "hil"
    log = proc.log_path.read_text(errors="replace")   # closed by stop()
    result_file = run_dir / "mission.json"
    result = json.loads(result_file.read_text()) if result_file.exists() else {}
    series: dict[str, list] = {}
    if (run_dir / "bag").exists():
        with AnyReader([run_dir / "bag"]) as reader:
            for conn, _, raw in reader.messages():
                series.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return HilRun(code, log, run_dir, wall_s, result, series)


def _last_status(run: HilRun, name: str) -> dict:
    found = [s for m in run.series.get(topics.DIAGNOSTICS, []) for s in m.status
             if s.name == name]
    assert found, f"no '{name}' status on /diagnostics"
    return {kv.key: kv.value for kv in found[-1].values}


@pytest.mark.ros
@pytest.mark.firmware
@pytest.mark.slow
@pytest.mark.long
def test_hil_mission_completes_through_the_firmware(hil_run):
    assert hil_run.code == 0, hil_run.log[-4000:]
    legs = hil_run.result["legs"]
    assert [leg["success"] for leg in legs] == [True] * len(load_mission(MISSION).legs), legs
    assert "firmware booted" in hil_run.log
    link = _last_status(hil_run, "vbs_driver: link")
    assert link["backend"] == "serial" and link["state"] == "streaming"
    assert link["firmware_version"] == protocol.FIRMWARE_VERSION   # from the ready banner
    # the driver never sends what the firmware refuses, and no reply went missing
    assert (link["naks"], link["timeouts"], link["firmware_rejected_commands"]) == ("0", "0", "0")
    print(f"\nHIL mission: {hil_run.wall_s:.1f} s wall for the launcher run; legs "
          f"{[round(leg['elapsed_s'], 1) for leg in legs]} s")


@pytest.mark.ros
@pytest.mark.firmware
@pytest.mark.slow
@pytest.mark.long
def test_plant_ground_truth_reaches_each_goal_within_tolerance(hil_run):
    mission = load_mission(MISSION)
    states = hil_run.series[f"{NS}/{topics.PLANT_STATE}"]
    t = np.array([_stamp_s(m) for m in states])
    depth = np.array([m.depth_m for m in states])
    # The controller holds its band on the driver's estimate; the true depth differs by the
    # measurement: analogRead truncates (up to 1 count, eq. 8) and a count of noise and lag
    adc = PROFILE.sensor.adc
    depth_per_count = depth_per_count_m(adc.vref_v, adc.eq9_counts_max,   # eq. 9-11: 0.19 m
                                        PROFILE.sensor.transducer.slope_mpa_per_v,
                                        PROFILE.sea.density_kgpm3, PROFILE.sea.gravity_mps2)
    hold_allowance_m = mission.tolerance_m + 2 * depth_per_count
    # arrival is judged on the measurement: the true depth comes within the tolerance plus
    # the measurement's error at that moment (a count: 16x oversampled and dithered, the
    # estimate leads or lags the truth by up to that in real time on a loaded machine;
    # seen once: 0.505 m closest under the full suite's load)
    arrival_allowance_m = mission.tolerance_m + depth_per_count
    for leg, res in zip(mission.legs, hil_run.result["legs"], strict=True):
        start, end = res["start_time_s"], res["start_time_s"] + res["elapsed_s"]
        inside = (t >= start) & (t <= end)
        assert inside.sum() > 10, f"leg {res['leg']}: no plant state recorded"
        err = np.abs(depth[inside] - leg.depth_m)
        assert err.min() <= arrival_allowance_m, f"leg {res['leg']}: closest {err.min():.2f} m"
        held = (t >= end - leg.hold_s) & (t <= end)
        if leg.hold_s > 0:
            mean_err = abs(depth[held].mean() - leg.depth_m)
            assert mean_err <= hold_allowance_m, f"leg {res['leg']}: held {mean_err:.2f} m off"
    assert abs(depth[-1] - mission.legs[-1].depth_m) <= mission.tolerance_m, depth[-1]
    assert depth.max() >= mission.legs[0].depth_m - mission.tolerance_m


@pytest.mark.ros
@pytest.mark.firmware
@pytest.mark.slow
@pytest.mark.long
def test_telemetry_topic_carries_the_firmware_frames(hil_run):
    frames = hil_run.series[f"{NS}/{topics.UNO_TELEMETRY}"]
    assert len(frames) > 100
    period_ms = defaults(DRIVER_PARAMETERS)["serial.telemetry_period_ms"]   # set by the driver
    seq = np.array([f.seq for f in frames])
    uno_ms = np.array([f.uno_time_ms for f in frames])
    assert np.all(np.diff(seq) == 1), "every firmware frame reached the topic once, in order"
    # millis() of the firmware, one frame per period (1 ms: millis granularity + loop jitter)
    assert np.all(np.abs(np.diff(uno_ms) - period_ms) <= 1), np.unique(np.diff(uno_ms))
    assert all(f.pressure_adc_samples == board.OVERSAMPLE for f in frames)

    # the ADC counts are what the plant put on A0: eq. 10 inverted (V = V_off + P_gauge/k)
    # and eq. 9 inverted (counts = V / V_ref x 1023), from the plant's true pressure
    transducer, adc = PROFILE.sensor.transducer, PROFILE.sensor.adc
    press = hil_run.series[f"{NS}/{topics.PLANT_PRESSURE}"]
    t_press = [_stamp_s(m) for m in press]
    errors = []
    for f in frames:
        i = bisect.bisect_right(t_press, _stamp_s(f)) - 1   # latest plant frame before it
        if i < 0:
            continue
        gauge_pa = press[i].fluid_pressure - PROFILE.sea.atmospheric_pressure_pa
        volts = transducer.offset_v + gauge_pa / PA_PER_MPA / transducer.slope_mpa_per_v
        errors.append(f.pressure_adc - volts / adc.vref_v * adc.eq9_counts_max)
    errors = np.array(errors)
    noise_counts = transducer.noise_std_v / adc.vref_v * adc.eq9_counts_max
    # analogRead truncates (error in (-1, 0] count), plus the transducer noise (one draw per
    # frame, 16 identical reads), plus up to a frame of motion (< 0.4 m/s x 0.1 s = 0.2 count)
    assert abs(errors.mean()) <= 1.0, errors.mean()
    assert np.abs(errors).max() <= 1.0 + 5 * noise_counts + 0.2, np.abs(errors).max()

    # flow pulses: the firmware counted the water the plant moved (450 pulses/L, eq. of
    # the hall sensor), within 3 % + 5 pulses (the bridge lags a frame) plus one pulse per
    # burst of flow (a pulse train that starts from 0 Hz and stops within a pulse period
    # loses or gains up to one edge; the hold's short valve pulses make many such bursts)
    # only the water moved while the firmware was reporting (the plant runs on for a
    # moment after the driver has stopped reading the board at shutdown)
    t_first, t_last = _stamp_s(frames[0]), _stamp_s(frames[-1])
    volume = np.array([m.water_volume_m3 for m in hil_run.series[f"{NS}/{topics.PLANT_TANK}"]
                       if t_first <= _stamp_s(m) <= t_last])
    moved = np.abs(np.diff(volume))
    moved_pulses = moved.sum() / M3_PER_LITRE * PROFILE.sensor.flow.pulses_per_litre
    flowing = moved > 1e-9
    bursts = int(np.count_nonzero(flowing[1:] & ~flowing[:-1]) + flowing[0])
    counted = frames[-1].flow_pulses - frames[0].flow_pulses
    assert moved_pulses > 100, "the mission moves water"
    assert abs(counted - moved_pulses) <= 5 + 0.03 * moved_pulses + bursts, \
        (counted, moved_pulses, bursts)


@pytest.mark.ros
@pytest.mark.firmware
@pytest.mark.slow
@pytest.mark.long
def test_pump_commands_within_limits_at_driver_and_firmware(hil_run):
    pump = PROFILE.pump
    cmds = hil_run.series[f"{NS}/{topics.PUMP_COMMAND}"]
    assert any(c.direction == 1 for c in cmds) and any(c.direction == -1 for c in cmds)
    for c in cmds:
        assert c.direction in (-1, 0, 1)
        if c.direction != 0:
            assert pump.min_voltage_v <= c.voltage_v <= pump.max_voltage_v, c
    pwm_low = board.pump_pwm_for_mv(round(pump.min_voltage_v * 1000))
    pwm_high = board.pump_pwm_for_mv(round(pump.max_voltage_v * 1000))
    frames = hil_run.series[f"{NS}/{topics.UNO_TELEMETRY}"]
    running = [f for f in frames if f.pump_direction != 0]
    assert running, "the firmware ran the pump"
    assert all(pwm_low <= f.pump_pwm <= pwm_high for f in running)
    assert all(f.pump_pwm == 0 for f in frames if f.pump_direction == 0)
    assert not any(f.fill_valve_open and f.drain_valve_open for f in frames)


@pytest.mark.ros
@pytest.mark.firmware
@pytest.mark.slow
@pytest.mark.long
def test_emulator_keeps_wall_time_with_the_graph_running(hil_run):
    emu = _last_status(hil_run, "vbs: uno emulator")
    ratio, worst = float(emu["sim_wall_ratio"]), float(emu["sim_wall_ratio_min_window"])
    # independent of the harness: the firmware's millis() against the driver's wall stamps
    frames = hil_run.series[f"{NS}/{topics.UNO_TELEMETRY}"]
    firmware_ratio = ((frames[-1].uno_time_ms - frames[0].uno_time_ms) / 1000.0
                      / (_stamp_s(frames[-1]) - _stamp_s(frames[0])))
    print(f"\nemulator sim/wall: x{ratio:.4f} over {float(emu['wall_s']):.1f} s (worst "
          f"{emu['window_s']} s window x{worst:.4f}); firmware millis/wall x{firmware_ratio:.4f}")
    # 5 % behind would stretch the firmware's watchdog and telemetry period by as much
    assert 0.95 <= ratio <= 1.05 and 0.95 <= firmware_ratio <= 1.05
    assert worst >= 0.9
    assert emu["rx_dropped"] == "0" and emu["tx_lost"] == "0"


@pytest.mark.ros
@pytest.mark.firmware
@pytest.mark.slow
@pytest.mark.long
def test_plant_meets_the_board_every_tick_and_publishes_once_a_frame(hil_run):
    """The HIL plant ticks at cosim_rate_hz (the pins' timing in, A0 and the flow pulses
    out) but publishes its ground truth at telemetry_rate_hz, as the simulated plant does."""
    states = hil_run.series[f"{NS}/{topics.PLANT_STATE}"]
    t = np.array([_stamp_s(m) for m in states])
    rate_hz = (len(t) - 1) / (t[-1] - t[0])
    frame_hz = defaults(plant_params.PARAMETERS)["telemetry_rate_hz"]
    print(f"\nHIL plant: {rate_hz:.2f} Hz of plant states (frames {frame_hz:.0f} Hz, ticks "
          f"{defaults(hil_plant_params.PARAMETERS)['cosim_rate_hz']:.0f} Hz)")
    assert rate_hz == pytest.approx(frame_hz, rel=0.05)


@pytest.mark.ros
@pytest.mark.firmware
@pytest.mark.slow
@pytest.mark.long
def test_pty_link_removed_after_the_run(hil_run):
    link = hil_run.run_dir / HIL_PTY_LINK
    assert not link.is_symlink() and not link.exists()


@pytest.mark.ros
@pytest.mark.firmware
def test_hil_plant_refuses_lockstep(avr_toolchain, start_python, tmp_path):
    node = start_python("-m", "vbs_drivers.nodes.hil_plant_node", "--ros-args",
                        "-p", "publish_clock:=true", "-p", "lockstep:=true",
                        "-p", f"pty_link:={tmp_path / 'uno.pty'}", name="hil_plant")
    assert node.proc.wait(timeout=30) == 2, node.output()[-2000:]
    assert "real time only" in node.output() and "publish_clock" in node.output()
    assert not (tmp_path / "uno.pty").exists(), "no emulator started, no link left"
