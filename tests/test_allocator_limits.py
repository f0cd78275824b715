"""Ballast allocator: pump curve inverse, interlocks, sequencing, rejection counting.

Numbers: the paper's pump (section 4.2: 4.5 L/min at 12 V, 9-14 V, 6.8 bar) and the
standalone profile (7.24 kg tank, 5 kg usable; rated depth 60 m; rho = 1025 kg/m^3).
"""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vbs_drivers.allocator import (
    PUMP_MAX_FLOW,
    PUMP_MIN_FLOW,
    REJECTED,
    SEQUENCING,
    BallastAllocator,
    BallastRequest,
    Mode,
    TankReading,
)
from vbs_drivers.interlocks import (
    ESTIMATE_INVALID,
    PUMP_PRESSURE_LIMIT,
    RATED_DEPTH,
    TANK_EMPTY,
    TANK_FULL,
)
from vbs_drivers.limits import DriverLimits
from vbs_sim.limits import LimitsError
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile

PROFILE = load_profile("standalone_vbs")
RHO, G, P_ATM = 1025.0, 9.81, 101325.0
Q_RATED_M3PS = 4.5e-3 / 60.0        # paper: 4.5 L/min at 12 V


def sea_pa(depth_m: float) -> float:
    return P_ATM + RHO * G * depth_m


def reading(mass_kg: float = 2.5, depth_m: float = 10.0, air_pa: float = P_ATM) -> TankReading:
    return TankReading(water_mass_kg=mass_kg, sea_pressure_pa=sea_pa(depth_m),
                       tank_air_pressure_pa=air_pa)


@pytest.fixture
def alloc() -> BallastAllocator:
    return BallastAllocator(PROFILE)


def test_limits_come_from_the_paper_profile(alloc):
    lim = alloc.limits
    assert (lim.pump_min_voltage_v, lim.pump_max_voltage_v) == (9.0, 14.0)
    assert lim.pump_max_pressure_pa == pytest.approx(6.8e5)
    assert lim.rated_depth_m == 60.0
    # 7.24 kg tank, 5 kg usable (eq. 3 with eta_v = 0.6906); 1e-3 kg: rounding of the profile
    assert lim.tank_capacity_kg == pytest.approx(7.24, abs=1e-3)
    assert lim.tank_full_water_mass_kg == pytest.approx(5.0, abs=1e-3)


def test_fill_rate_maps_to_voltage_through_pump_curve_inverse(alloc):
    # sea pressure above tank air: head <= 0, so Q = Q_rated V / 12 V  ->  V = 12 Q / Q_rated
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, rate_kg_s=0.07), reading())
    expected_v = 12.0 * (0.07 / RHO) / Q_RATED_M3PS
    assert limited == ""
    assert cmd.pump_direction == 1 and cmd.fill_valve_open and not cmd.drain_valve_open
    assert cmd.pump_voltage_v == pytest.approx(expected_v, rel=1e-9)
    assert alloc.pump.flow_m3ps(cmd.pump_voltage_v, -1.0) * RHO == pytest.approx(0.07)


def test_drain_opens_drain_valve_and_compensates_the_head(alloc):
    r = reading(depth_m=15.0)  # drain works against sea - tank air (1.5 bar)
    head = r.sea_pressure_pa - r.tank_air_pressure_pa
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, rate_kg_s=-0.06), r)
    assert limited == ""
    assert cmd.pump_direction == -1 and cmd.drain_valve_open and not cmd.fill_valve_open
    # the head lowers the flow (vbs_sim pump model): more than the free-flow voltage, and
    # the model at the chosen voltage and this head delivers the wanted rate
    assert cmd.pump_voltage_v > 12.0 * (0.06 / RHO) / Q_RATED_M3PS
    assert alloc.pump.flow_m3ps(cmd.pump_voltage_v, head) * RHO == pytest.approx(0.06, rel=1e-9)


def test_rate_above_14v_flow_is_clipped_and_reported(alloc):
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, rate_kg_s=0.2), reading())
    assert limited == PUMP_MAX_FLOW
    assert cmd.pump_voltage_v == 14.0
    assert alloc.status.allocated_rate_kg_s == pytest.approx(14.0 / 12.0 * Q_RATED_M3PS * RHO)


def test_rate_below_9v_flow_uses_deadband_then_9v(alloc):
    q9_kgps = 9.0 / 12.0 * Q_RATED_M3PS * RHO             # 0.0577 kg/s
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, 0.4 * q9_kgps), reading())
    assert limited == PUMP_MIN_FLOW and cmd.pump_direction == 0 and cmd.pump_voltage_v == 0.0
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, 0.6 * q9_kgps), reading())
    assert limited == PUMP_MIN_FLOW and cmd.pump_direction == 1 and cmd.pump_voltage_v == 9.0


def test_tank_full_stops_filling_but_allows_draining(alloc):
    full = reading(mass_kg=alloc.limits.tank_full_water_mass_kg)
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, 0.07), full)
    assert limited == TANK_FULL and cmd.pump_direction == 0 and not cmd.fill_valve_open
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, -0.07), full)
    assert limited == "" and cmd.pump_direction == -1


def test_tank_empty_stops_draining_but_allows_filling(alloc):
    empty = reading(mass_kg=0.0)
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, -0.07), empty)
    assert limited == TANK_EMPTY and cmd.pump_direction == 0 and not cmd.drain_valve_open
    cmd, _ = alloc.allocate(BallastRequest(Mode.RATE, 0.07), empty)
    assert cmd.pump_direction == 1


def test_rated_depth_refuses_filling_but_allows_draining(alloc):
    deep = reading(depth_m=60.0)
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, 0.07), deep)
    assert limited == RATED_DEPTH and cmd.pump_direction == 0
    cmd, _ = alloc.allocate(BallastRequest(Mode.RATE, -0.07), deep)
    assert cmd.pump_direction == -1
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, 0.07), reading(depth_m=59.9))
    assert limited == "" and cmd.pump_direction == 1


def test_pump_pressure_limit_stops_drain_against_more_than_6_8_bar(alloc):
    # 70 m: sea 8.05 bar abs vs 1.01 bar air -> 7.04 bar head > 6.8 bar
    r = reading(depth_m=70.0)
    assert r.sea_pressure_pa - r.tank_air_pressure_pa > 6.8e5
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, -0.07), r)
    assert limited == PUMP_PRESSURE_LIMIT and cmd.pump_direction == 0
    assert not cmd.drain_valve_open
    # 66 m: 6.64 bar head, under the limit: drains
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, -0.07), reading(depth_m=66.0))
    assert cmd.pump_direction == -1 and limited != PUMP_PRESSURE_LIMIT


def test_nan_estimate_keeps_the_pump_off(alloc):
    cmd, limited = alloc.allocate(BallastRequest(Mode.RATE, 0.07),
                                  TankReading(math.nan, sea_pa(5.0), P_ATM))
    assert limited == ESTIMATE_INVALID and cmd.pump_direction == 0


@pytest.mark.parametrize("request_, reason_word", [
    (BallastRequest(Mode.RATE, math.nan), "not finite"),
    (BallastRequest(Mode.RATE, math.inf), "not finite"),
    (BallastRequest(Mode.RATE, 0.6), "outside"),
    (BallastRequest(9), "mode"),
    (BallastRequest(Mode.TARGET_MASS, 0.0, 6.0), "outside"),
    (BallastRequest(Mode.TARGET_MASS, 0.0, math.nan), "not finite"),
])
def test_invalid_requests_are_rejected_counted_and_not_applied(alloc, request_, reason_word):
    alloc.allocate(BallastRequest(Mode.RATE, 0.07), reading())   # in force: fill
    cmd, limited = alloc.allocate(request_, reading())
    assert limited == REJECTED
    assert alloc.status.rejected_count == 1 and alloc.status.accepted_count == 1
    assert reason_word in alloc.status.last_reject_reason
    assert alloc.request == BallastRequest(Mode.RATE, 0.07, 0.0)   # previous one kept
    assert cmd.pump_direction == 1                                  # not clipped into action


def test_valve_opens_before_pump_and_pump_stops_before_valve_closes(alloc):
    settle = alloc.limits.valve_settle_s
    r = reading()
    fill = BallastRequest(Mode.RATE, 0.07)
    cmd, limited = alloc.allocate(fill, r, t_s=0.0)
    assert cmd.fill_valve_open and cmd.pump_direction == 0 and limited == SEQUENCING
    cmd, _ = alloc.allocate(fill, r, t_s=0.5 * settle)
    assert cmd.fill_valve_open and cmd.pump_direction == 0
    cmd, _ = alloc.allocate(fill, r, t_s=settle)
    assert cmd.fill_valve_open and cmd.pump_direction == 1
    idle = BallastRequest(Mode.IDLE)
    cmd, _ = alloc.allocate(idle, r, t_s=1.0)
    assert cmd.pump_direction == 0 and cmd.fill_valve_open       # pump off, valve still open
    cmd, _ = alloc.allocate(idle, r, t_s=1.0 + settle)
    assert cmd.pump_direction == 0 and not cmd.fill_valve_open


def test_reversal_closes_the_fill_valve_before_the_drain_valve_opens(alloc):
    settle = alloc.limits.valve_settle_s
    r = reading()
    alloc.allocate(BallastRequest(Mode.RATE, 0.07), r, t_s=0.0)
    alloc.allocate(BallastRequest(Mode.RATE, 0.07), r, t_s=settle)
    drain = BallastRequest(Mode.RATE, -0.07)
    seen = []
    t = settle
    for _ in range(10):
        t += 0.5 * settle
        cmd, _ = alloc.allocate(drain, r, t_s=t)
        seen.append((cmd.fill_valve_open, cmd.drain_valve_open, cmd.pump_direction))
    assert (False, False, 0) in seen                       # passed through "all closed"
    assert seen[-1] == (False, True, -1)
    assert all(not (f and d) for f, d, _ in seen)


def test_emergency_surface_drains_at_14v_until_the_empty_limit(alloc):
    cmd, _ = alloc.allocate(BallastRequest(Mode.EMERGENCY_SURFACE), reading(mass_kg=3.0))
    assert cmd.pump_direction == -1 and cmd.pump_voltage_v == 14.0
    cmd, limited = alloc.allocate(BallastRequest(Mode.EMERGENCY_SURFACE), reading(mass_kg=0.0))
    assert cmd.pump_direction == 0 and limited == TANK_EMPTY


def test_target_mass_mode_reaches_the_target_on_the_real_plant():
    """Closed loop allocator + vbs_sim Plant (plant's true mass as the reading)."""
    plant = Plant(PROFILE, initial_depth_m=5.0, initial_water_mass_kg=2.5, seed=1)
    alloc = BallastAllocator(PROFILE)
    dt = 0.05
    target = 3.2
    for _ in range(int(40.0 / dt)):
        s = plant.state
        cmd, _ = alloc.allocate(BallastRequest(Mode.TARGET_MASS, 0.0, target),
                                TankReading(s.water_mass_kg, s.sea_pressure_pa,
                                            s.tank_air_pressure_pa), t_s=s.t_s)
        plant.step(dt, cmd)
    # within the tolerance plus what one step at the 9 V minimum flow moves (0.058 kg/s x dt)
    # plus the passive trickle while the valve settles closed
    q9 = 9.0 / 12.0 * Q_RATED_M3PS * RHO
    assert abs(plant.state.water_mass_kg - target) <= (alloc.limits.target_mass_tolerance_kg
                                                       + q9 * (dt + alloc.limits.valve_settle_s)
                                                       + 0.01)


def test_invalid_limit_names_the_field():
    with pytest.raises(LimitsError, match="valve_settle_s"):
        DriverLimits.from_profile(PROFILE, overrides={"valve_settle_s": -1.0})
    with pytest.raises(LimitsError, match="no_such_limit"):
        DriverLimits.from_profile(PROFILE, overrides={"no_such_limit": 1.0})


requests = st.one_of(
    st.builds(BallastRequest, st.just(int(Mode.RATE)),
              st.one_of(st.floats(-0.6, 0.6), st.sampled_from([math.nan, math.inf, -math.inf]))),
    st.builds(BallastRequest, st.just(int(Mode.TARGET_MASS)), st.just(0.0),
              st.one_of(st.floats(-1.0, 7.0), st.just(math.nan))),
    st.builds(BallastRequest, st.sampled_from([0, 3, 4, 255])),
)
readings = st.builds(TankReading, st.one_of(st.floats(-0.5, 7.5), st.just(math.nan)),
                     st.one_of(st.floats(5.0e4, 1.0e6), st.just(math.nan)),
                     st.floats(5.0e4, 5.0e5))


@settings(max_examples=100, deadline=None)
@given(steps=st.lists(st.tuples(requests, readings, st.floats(0.0, 0.2)), min_size=1,
                      max_size=40))
def test_property_actuator_commands_are_always_safe(steps):
    alloc = BallastAllocator(PROFILE)
    lim = alloc.limits
    t = 0.0
    opened_at: dict[int, float] = {}
    for request_, r, dt in steps:
        t += dt
        cmd, _ = alloc.allocate(request_, r, t_s=t)
        assert not (cmd.fill_valve_open and cmd.drain_valve_open)
        for d, is_open in ((1, cmd.fill_valve_open), (-1, cmd.drain_valve_open)):
            if is_open:
                opened_at.setdefault(d, t)
            else:
                opened_at.pop(d, None)
        if cmd.pump_direction != 0:
            path_open = cmd.fill_valve_open if cmd.pump_direction == 1 else cmd.drain_valve_open
            assert path_open
            assert t - opened_at[cmd.pump_direction] >= lim.valve_settle_s - 1e-12
            assert lim.pump_min_voltage_v <= cmd.pump_voltage_v <= lim.pump_max_voltage_v
            # never pumping into an interlock
            assert cmd.pump_direction not in {d for ds in
                                              alloc.status.active_interlocks.values() for d in ds}
        else:
            assert cmd.pump_voltage_v == 0.0
