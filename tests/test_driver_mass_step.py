"""MODE_MASS_STEP: a signed water mass -> ONE timed pulse sized from the models, checked
against vbs_sim's physics (a Plant with the valve open / the pump on for exactly the pulse's
phases moves the requested mass), once per step id, through the interlocks, clipped to the
pulse limits; and the message path (pulse_ms on pump/valve commands) from a driver process
to a real subscriber."""
from __future__ import annotations

import math

import pytest
from driver_peers import UnoSource, stamp, stamp_s, start_driver
from vbs_drivers.allocator import SEQUENCING, BallastAllocator, BallastRequest, Mode
from vbs_drivers.driver_core import NS_PER_S, DriverCore
from vbs_drivers.interlocks import NO_RETURN, RATED_DEPTH, TANK_EMPTY, TANK_FULL, TankReading
from vbs_drivers.limits import DriverLimits
from vbs_drivers.nodes.driver_params import CHECKS, PARAMETERS
from vbs_drivers.pulses import PULSE_MAX, PULSE_MIN, PULSE_MS_MAX, pulse_phases
from vbs_drivers.telemetry import RawTelemetry
from vbs_sim.calibration import Calibration
from vbs_sim.parameters import validate
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile

from vbs_interfaces.msg import (
    ActuatorState,
    BallastCommand,
    PumpCommand,
    TankState,
    ValveCommand,
)

PROFILE = load_profile("standalone_vbs")
LIMITS = DriverLimits.from_profile(PROFILE)
PHYSICS_DT_S = 0.001   # the plant node splits its steps at the Uno's pulse edges (1 ms tick)


def reading_of(plant: Plant, allowance_kg: float = math.inf) -> TankReading:
    s = plant.state
    return TankReading(s.water_mass_kg, s.sea_pressure_pa, s.tank_air_pressure_pa,
                       allowance_kg)


def run_pulse(plant: Plant, pulse) -> float:
    """Apply what the Uno's outputs do during the pulse; returns the water it moved [kg]."""
    m0 = plant.state.water_mass_kg
    for duration_s, cmd in pulse_phases(pulse):
        n = max(1, round(duration_s / PHYSICS_DT_S))
        for _ in range(n):
            plant.step(duration_s / n, cmd)
    return plant.state.water_mass_kg - m0


def step(alloc: BallastAllocator, reading: TankReading, mass_kg: float, step_id: int,
         t_s: float | None = 0.0):
    cmd, limited = alloc.allocate(BallastRequest(Mode.MASS_STEP, mass_step_kg=mass_kg,
                                                 step_id=step_id), reading, t_s)
    return cmd, limited, alloc.take_pulse()


# -- sizing against the plant ------------------------------------------------------------------
@pytest.mark.parametrize("depth_m", [5.0, 30.0, 60.0])
@pytest.mark.parametrize("mass_kg", [0.001, 0.005, 0.02, 0.1, -0.001, -0.005, -0.02, -0.05])
def test_pulse_moves_the_requested_mass_in_the_plant(depth_m, mass_kg):
    """The sizer alone (at 60 m the rated-depth interlock refuses fills; the sizing is
    still checked there, as a vehicle a little shallower gets it)."""
    plant = Plant(PROFILE, initial_depth_m=depth_m, seed=1)
    plan = BallastAllocator(PROFILE).sizer.size(mass_kg, reading_of(plant))
    pulse = plan.pulse
    assert pulse is not None and plan.limited_by == "", plan
    moved = run_pulse(plant, pulse)
    # tolerance: 2 % model error (the head and the cushion change during the pulse) plus
    # the Uno's 1 ms tick at the pulse's rate
    tol = 0.02 * abs(mass_kg) + plan.rate_kg_s * 0.001
    assert moved == pytest.approx(mass_kg, abs=tol), (pulse, moved)
    # the reported estimate is what moved, within the same tolerance
    assert plan.mass_kg == pytest.approx(moved, abs=tol)
    assert 1 <= pulse.duration_ms <= PULSE_MS_MAX


def test_fill_at_depth_is_a_valve_pulse_and_drain_a_pump_pulse_at_the_lowest_voltage():
    for depth_m in (30.0, 59.9):
        plant = Plant(PROFILE, initial_depth_m=depth_m, seed=1)
        fill = step(BallastAllocator(PROFILE), reading_of(plant), 0.01, 1)[2]
        drain = step(BallastAllocator(PROFILE), reading_of(plant), -0.01, 1)[2]
        assert fill.voltage_v == 0.0 and fill.direction == 1        # passive inflow
        assert drain.voltage_v == LIMITS.pump_min_voltage_v and drain.direction == -1
    # at 5 m the neutral tank's cushion is above the sea: no passive inflow, a pump fill
    plant = Plant(PROFILE, initial_depth_m=5.0, seed=1)
    assert plant.state.tank_air_pressure_pa > plant.state.sea_pressure_pa
    fill = step(BallastAllocator(PROFILE), reading_of(plant), 0.01, 1)[2]
    assert fill.voltage_v == LIMITS.pump_min_voltage_v and fill.direction == 1


def test_a_step_too_large_for_one_pulse_is_clipped_and_says_so():
    plant = Plant(PROFILE, initial_depth_m=60.0, seed=1)
    alloc = BallastAllocator(PROFILE)
    _, limited, pulse = step(alloc, reading_of(plant), -0.5, 1)   # drain at 60 m: slow pump
    assert limited == PULSE_MAX and pulse.duration_ms == PULSE_MS_MAX
    assert pulse.voltage_v == LIMITS.pump_max_voltage_v
    moved = run_pulse(plant, pulse)
    assert -0.5 < alloc.status.last_step_mass_kg < 0.0
    assert alloc.status.last_step_mass_kg == pytest.approx(moved, rel=0.02)
    # a step below what 1 ms moves is not sent
    _, limited, pulse = step(alloc, reading_of(plant), -1e-6, 2, None)
    assert pulse is None and limited == PULSE_MIN and alloc.status.last_step_mass_kg == 0.0


# -- once per id, through the interlocks -------------------------------------------------------
def test_each_step_id_is_carried_out_once_and_the_ballast_is_held_in_between():
    plant = Plant(PROFILE, initial_depth_m=30.0, seed=1)
    alloc = BallastAllocator(PROFILE)
    r = reading_of(plant)
    cmd, _, pulse = step(alloc, r, 0.01, 7, t_s=0.0)
    assert pulse is not None
    assert (cmd.pump_direction, cmd.fill_valve_open, cmd.drain_valve_open) == (0, False, False)
    assert alloc.status.last_step_id == 7 and alloc.status.pulse_active
    for t in (0.1, 0.2, 1.0):                                   # repeats: held, not redone
        cmd, _, again = step(alloc, r, 0.01, 7, t_s=t)
        assert again is None and cmd.pump_direction == 0 and not cmd.fill_valve_open
    assert not alloc.status.pulse_active
    assert step(alloc, r, -0.004, 8, t_s=1.1)[2].direction == -1  # a new id: a new pulse
    assert alloc.status.last_step_id == 8 and alloc.status.last_step_mass_kg < 0.0
    assert alloc.status.pulses_started == 2


def test_a_new_step_waits_for_the_running_pulse_and_for_the_valves_to_settle():
    plant = Plant(PROFILE, initial_depth_m=30.0, seed=1)
    alloc = BallastAllocator(PROFILE)
    r = reading_of(plant)
    first = step(alloc, r, 0.1, 1, t_s=0.0)[2]                  # ~0.75 s valve pulse
    _, limited, pulse = step(alloc, r, 0.01, 2, t_s=0.1)
    assert pulse is None and limited == SEQUENCING
    end_s = first.duration_ms / 1000.0
    assert step(alloc, r, 0.01, 2, t_s=end_s + 0.01)[2] is not None
    # after a RATE fill the pump stops and the valve closes first
    alloc = BallastAllocator(PROFILE)
    alloc.allocate(BallastRequest(Mode.RATE, 0.07), r, 0.0)
    alloc.update(r, 0.1)
    assert alloc.sequencer.state.phase.value == "running"
    _, limited, pulse = step(alloc, r, 0.01, 1, t_s=0.2)
    assert pulse is None and limited == SEQUENCING
    t, started = 0.2, None
    while started is None and t < 1.0:
        t += 0.02
        started = step(alloc, r, 0.01, 1, t_s=t)[2]
    assert started is not None and t >= 0.2 + 2 * LIMITS.valve_settle_s - 1e-9


def test_interlocks_refuse_or_clip_a_step():
    deep = Plant(PROFILE, initial_depth_m=LIMITS.rated_depth_m + 1.0, seed=1)
    alloc = BallastAllocator(PROFILE)
    _, limited, pulse = step(alloc, reading_of(deep), 0.01, 1, None)
    assert pulse is None and limited == RATED_DEPTH
    assert alloc.status.last_step_id == 1 and alloc.status.last_step_mass_kg == 0.0
    assert step(alloc, reading_of(deep), -0.01, 2, None)[2] is not None   # drain: allowed
    # the no-return allowance clips a fill, zero allowance refuses it
    mid = Plant(PROFILE, initial_depth_m=30.0, seed=1)
    alloc = BallastAllocator(PROFILE)
    _, limited, pulse = step(alloc, reading_of(mid, allowance_kg=0.004), 0.02, 1, None)
    assert limited == NO_RETURN and 0.0 < alloc.status.last_step_mass_kg <= 0.0045
    _, limited, pulse = step(alloc, reading_of(mid, allowance_kg=0.0), 0.02, 2, None)
    assert pulse is None and limited == NO_RETURN
    # the tank's room
    s = mid.state
    full = TankReading(LIMITS.tank_full_water_mass_kg - 0.003, s.sea_pressure_pa,
                       s.tank_air_pressure_pa)
    _, limited, _ = step(alloc, full, 0.02, 3, None)
    assert limited == TANK_FULL and alloc.status.last_step_mass_kg <= 0.0035
    empty = TankReading(LIMITS.tank_empty_water_mass_kg, s.sea_pressure_pa,
                        s.tank_air_pressure_pa)
    _, limited, pulse = step(alloc, empty, -0.02, 4, None)
    assert pulse is None and limited == TANK_EMPTY


def test_a_non_finite_or_oversized_step_is_rejected():
    alloc = BallastAllocator(PROFILE)
    assert alloc.validate(BallastRequest(Mode.MASS_STEP, mass_step_kg=math.nan))
    assert alloc.validate(BallastRequest(Mode.MASS_STEP, mass_step_kg=6.0))
    assert alloc.validate(BallastRequest(Mode.MASS_STEP, mass_step_kg=-0.01)) == ""


# -- DriverCore -------------------------------------------------------------------------------
ADC_30M = (0.5 + 1025 * 9.81 * 30.0 / 0.4e6) * 1023 / 5.0


def frame(t_s: float, seq: int) -> RawTelemetry:
    return RawTelemetry(stamp_s=t_s, seq=seq, uno_time_ms=int(t_s * 1e3),
                        pressure_adc=ADC_30M, pressure_adc_samples=16, flow_pulses=0,
                        pump_pwm=0, pump_direction=0, fill_valve_open=False,
                        drain_valve_open=False, failsafe_active=False, rejected_commands=0)


def test_driver_core_answers_a_step_with_its_pulse_and_reports_it():
    # below the neutral 2.5 kg: a fill step needs no proof of the drain path
    params = validate(PARAMETERS, {"initial_water_mass_kg": 2.4}, CHECKS)
    core = DriverCore(PROFILE, params, Calibration())
    core.on_telemetry(frame(0.0, 0))
    sc = core.on_ballast(BallastRequest(Mode.MASS_STEP, mass_step_kg=0.003, step_id=5), 0)
    assert sc.pulse is not None and sc.pulse.direction == 1 and sc.pulse.voltage_v == 0.0
    assert sc.command.pump_direction == 0 and not sc.command.fill_valve_open
    out = core.on_telemetry(frame(0.01, 1))
    assert out.actuators.pulse_active and out.actuators.last_step_id == 5
    assert out.actuators.last_step_mass_kg == pytest.approx(0.003, rel=0.05)
    sc = core.on_ballast(BallastRequest(Mode.MASS_STEP, mass_step_kg=0.003, step_id=5),
                         int(0.1 * NS_PER_S))
    assert sc.pulse is None                                     # the same id: held


# -- the message path: a driver process, a real subscriber -------------------------------------
@pytest.mark.ros
def test_a_mass_step_reaches_the_plant_topics_as_one_timed_pulse(ros, start_python, tmp_path):
    driver = start_driver(start_python, tmp_path)
    pumps = ros.collect(PumpCommand, "pump/command")
    valves = ros.collect(ValveCommand, "valves/command")
    states = ros.collect(ActuatorState, "actuators/state")
    ballast = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
    assert ros.wait_for(lambda: ballast.get_subscription_count() > 0 and
                        ros.node.count_subscribers("uno/telemetry") > 0, 20), driver.output()
    uno = UnoSource(ros.node, depth_m=30.0)
    try:
        assert ros.wait_for(lambda: len(states) >= 3, 20), driver.output()

        def send(mass_kg: float, step_id: int):
            cmd = BallastCommand(mode=BallastCommand.MODE_MASS_STEP, mass_step_kg=mass_kg,
                                 step_id=step_id, source="/test_harness")
            cmd.header.stamp = stamp(uno.t)
            ballast.publish(cmd)

        def pulsed(msgs):
            return [m for m in msgs if m.pulse_ms > 0]

        # a 3 g fill at 30 m: a valve pulse on valves/command, the pump command idle
        for _ in range(5):      # repeats of one id: one pulse
            send(0.003, 1)
            ros.wait_for(lambda: False, 0.1)
        assert ros.wait_for(lambda: pulsed(valves), 5), driver.output()
        ros.wait_for(lambda: False, 0.3)
        (v,) = pulsed(valves)
        assert v.fill_valve_open and not v.drain_valve_open and 20 <= v.pulse_ms <= 80
        twin = [p for p in pumps if stamp_s(p.header.stamp) == stamp_s(v.header.stamp)]
        assert twin and all(p.direction == 0 and p.pulse_ms == 0 for p in twin)
        assert ros.wait_for(lambda: any(s.last_step_id == 1 for s in states), 5)
        done = next(s for s in states if s.last_step_id == 1)
        assert done.last_step_mass_kg == pytest.approx(0.003, rel=0.05)
        # a 2 g drain: a pump pulse at 9 V on pump/command, the valve command idle
        send(-0.002, 2)
        assert ros.wait_for(lambda: pulsed(pumps), 5), driver.output()
        (p,) = pulsed(pumps)
        assert p.direction == -1 and p.voltage_v == pytest.approx(9.0) and p.pulse_ms > 0
        twin = [v for v in valves if stamp_s(v.header.stamp) == stamp_s(p.header.stamp)]
        assert twin and all(not v.fill_valve_open and not v.drain_valve_open and
                            v.pulse_ms == 0 for v in twin)
        assert ros.wait_for(lambda: any(s.last_step_id == 2 and s.last_step_mass_kg < 0
                                        for s in states), 5)
    finally:
        uno.stop()


@pytest.mark.ros
def test_a_mass_step_moves_the_plants_water_through_the_uno_twin(ros, start_python, tmp_path):
    """The whole path: driver -> pulse_ms -> the plant node's SimulatedUno (protocol 2 twin,
    millisecond pulse edges) -> vbs_sim physics; the plant's true tank water moves by the
    step (real time, the plant at 30 m, neutral)."""
    plant = start_python("-m", "vbs_sim.nodes.plant_node", "--ros-args",
                         "-p", "initial_depth_m:=30.0", "-p", "seed:=3", name="plant")
    driver = start_driver(start_python, tmp_path)
    truth = ros.collect(TankState, "plant/tank")
    states = ros.collect(ActuatorState, "actuators/state")
    ballast = ros.node.create_publisher(BallastCommand, "ballast/command", 10)
    # plant/tank too: with the 2 cores loaded (8.5) it once matched after the steps began
    assert ros.wait_for(lambda: ballast.get_subscription_count() > 0 and len(states) > 5
                        and len(truth) > 5, 30), plant.output() + driver.output()

    def hold_step(mass_kg: float, step_id: int, seconds: float) -> None:
        for _ in range(int(seconds / 0.1)):
            m = BallastCommand(mode=BallastCommand.MODE_MASS_STEP, mass_step_kg=mass_kg,
                               step_id=step_id, source="/test_harness")
            m.header.stamp = ros.node.get_clock().now().to_msg()
            ballast.publish(m)
            ros.wait_for(lambda: False, 0.1)

    hold_step(0.0, 0, 1.0)                      # step 0 of 0 kg: the owner, holding
    results = []
    for step_id, mass_kg in ((1, 0.010), (2, -0.005), (3, 0.003)):
        before = truth[-1].water_mass_kg
        hold_step(mass_kg, step_id, 1.5)
        moved = truth[-1].water_mass_kg - before
        done = next(s for s in reversed(states) if s.last_step_id == step_id)
        results.append((mass_kg, moved, done.last_step_mass_kg))
    print("mass steps through the twin (asked, moved, reported) [kg]:", results)
    # (one fresh-clone run with the 2 cores loaded saw the truth move -47 / -83 g for the
    # two fills while the driver reported them done: the nodes' output says why next time)
    why = (results, plant.output()[-4000:], driver.output()[-4000:])
    for mass_kg, moved, reported in results:
        # the model error of the sizing test (2 %) + 1 ms of flow (~0.1 g) + the tank
        # moving meanwhile (the vehicle drifts a few cm: the passive rate changes little)
        assert moved == pytest.approx(mass_kg, abs=0.03 * abs(mass_kg) + 2e-4), why
        assert reported == pytest.approx(moved, abs=0.03 * abs(mass_kg) + 2e-4), why
