"""vbs_control hold regulator and the estimator changes it relies on: quanta of the
hydraulics against independent formulas, the planned turnaround against the heave equation,
the hold closed loop on the physics core, the estimator with an offset flow count."""
from __future__ import annotations

import math

import numpy as np
import pytest
from vbs_bringup.closed_loop import LegSequence, Scenario, run_scenario, simulate
from vbs_control.estimator import DepthEstimator
from vbs_control.hold import HoldConfig, HoldRegulator
from vbs_control.model import VehicleModel
from vbs_control.step_ramp import PulseReport, StepLedger
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile
from vbs_sim.sensors import PressureTransducer

PERIOD_S = 0.1


@pytest.fixture(scope="module")
def profile():
    return load_profile("standalone_vbs")


@pytest.fixture(scope="module")
def model(profile):
    return VehicleModel.from_profile(profile)


def test_fill_quantum_at_60m_is_two_periods_of_orifice_flow(model, profile):
    """At 60 m the open fill valve alone passes Q = C_d A sqrt(2 dp / rho) (sea 7.05 bar vs
    cushion 1.55 bar): a one-period request keeps it open two periods (open + close). rel 2e-3:
    the circuit's laminar smoothing (dp / sqrt(dp + 1 kPa)) differs from sqrt(dp) by 0.1 %."""
    n = model.neutral_water_mass_kg
    dp = model.sea_pressure_pa(60.0) - model.tank_pressure_pa(n)
    area = math.pi * profile.valves.orifice_diameter_m**2 / 4.0
    q = profile.valves.discharge_coefficient * area * math.sqrt(2.0 * dp / 1025.0) * 1025.0
    assert model.passive_rate_kgps(+1, 60.0, n) == pytest.approx(q, rel=2e-3)
    assert model.pulse_quantum_kg(+1, 60.0, n, PERIOD_S) == pytest.approx(2 * q * PERIOD_S,
                                                                          rel=2e-3)
    assert 0.015 < model.pulse_quantum_kg(+1, 60.0, n, PERIOD_S) < 0.025   # the ~20 g


def test_drain_quantum_at_60m_is_one_period_of_the_9v_pump_flow(model, profile):
    """No passive drain at depth (sea > cushion): one period of the pump at 9 V against
    dp = p_sea - p_tank, Q = Q_rated 9/12 (1 - dp / 6.8 bar) (pump curve, f = 0)."""
    n = model.neutral_water_mass_kg
    dp = model.sea_pressure_pa(60.0) - model.tank_pressure_pa(n)
    p = profile.pump
    q = (p.rated_flow_lpm / 60000.0 * p.min_voltage_v / p.nominal_voltage_v
         * (1.0 - dp / p.shutoff_pressure_pa) * 1025.0)
    assert model.passive_rate_kgps(-1, 60.0, n) == 0.0
    assert model.pulse_quantum_kg(-1, 60.0, n, PERIOD_S) == pytest.approx(q * PERIOD_S,
                                                                          rel=1e-9)


def _free_stop_error(model, e, w, b, dt=0.01, t_max=600.0):
    """Integrate eq. 17 with constant dB from (e, w) until w changes sign: the stop point."""
    s = math.copysign(1.0, w)
    t = 0.0
    while w * s > 0.0 and t < t_max:
        a = model.acceleration_mps2(w, b)
        e += w * dt + 0.5 * a * dt * dt
        w += a * dt
        t += dt
    return e


def test_planned_turnaround_stops_the_vehicle_at_the_band_edge(model):
    """Moving away at 1 cm/s, 2 cm from the setpoint, neutral: the plan's buoyancy, held,
    stops it at band_m (eq. 17 integrated). 10 % of the band: the drag's help is taken as
    half its initial value over the stop."""
    hold = HoldRegulator(model, HoldConfig(band_m=0.1))
    res = hold.resolution_kg(20.0, model.neutral_water_mass_kg, PERIOD_S)
    b = hold.planned_buoyancy_kg(0.02, 0.01, 0.0, res)
    assert b is not None and b < 0.0
    assert _free_stop_error(model, 0.02, 0.01, b) == pytest.approx(0.1, abs=0.01)


def test_no_manoeuvre_while_returning_gently_inside_the_band(model):
    hold = HoldRegulator(model, HoldConfig(band_m=0.1))
    res = hold.resolution_kg(20.0, model.neutral_water_mass_kg, PERIOD_S)
    # 5 cm deep, rising at 5 mm/s, 1 g light: coming back, nothing to do
    assert hold.planned_buoyancy_kg(0.05, -0.005, -0.001, res) is None
    # moving away but already decelerating enough (5 g light, 2 mm/s): nothing to do
    assert hold.planned_buoyancy_kg(0.05, 0.002, -0.005, res) is None


def test_outside_the_band_at_rest_pushes_back_by_one_resolution_step(model):
    hold = HoldRegulator(model, HoldConfig(band_m=0.1))
    res = hold.resolution_kg(20.0, model.neutral_water_mass_kg, PERIOD_S)
    assert hold.planned_buoyancy_kg(0.3, 0.0, 0.0, res) == pytest.approx(-res)
    assert hold.planned_buoyancy_kg(-0.3, 0.0, 0.0, res) == pytest.approx(res)


def test_entered_during_a_transit_fill_the_first_step_waits_for_its_count(model):
    """The transit's output stage may still have a valve open when the hold takes over (in
    HIL at 59.5 m a 0.3 s fill: its 38 g were half counted, the hold's first step added
    28 g on top). With mass steps, the first step waits SETTLE_PERIODS + 1 periods after the
    valves closed; one entered 0.25 s after they closed waits the last 0.05 s."""
    n = model.neutral_water_mass_kg
    lim = (-1.0, 1.0)

    def steps(hold, periods):
        out = []
        for _ in range(periods):
            cmd = hold.update(PERIOD_S, 30.3, 0.0, -0.03, n - 0.03, 30.0, 0.05, 0.05, lim)
            out.append(cmd.step_kg)
        return out

    for closed_s, quiet in ((0.0, 2), (0.25, 0), (1.0, 0)):
        hold = HoldRegulator(model, HoldConfig(band_m=0.1))
        hold.step_mode = True
        hold.wait_for_count(closed_s, PERIOD_S)
        got = steps(hold, 4)
        assert got[:quiet] == [0.0] * quiet, (closed_s, got)
        assert got[quiet] != 0.0, (closed_s, got)     # then the planned step


def test_hold_at_30m_keeps_depth_with_closed_valves_most_of_the_time():
    """From rest and neutral at the setpoint (30 m, sea water, 10-bit sensor, flow pulses of
    2.3 g): the depth stays within 0.3 m (3 x band_m: one flow pulse of mass error drifts
    ~0.1 m in 20 s before it is seen and corrected) and the valves are closed > 90 % of the
    time (the hold moves the tank in short manoeuvres, it does not modulate a rate)."""
    run = run_scenario(Scenario("hold 30", 30.0, 30.0, hold_s=0.0), "cascaded_pid",
                       duration_s=150.0)
    err = run.depth_m - 30.0
    assert np.max(np.abs(err)) < 0.3
    open_fraction = np.mean((run.fill_valve > 0.5) | (run.drain_valve > 0.5))
    assert open_fraction < 0.1


def _pressure_depth(plant, tr):
    return tr.counts_to_depth_m(plant.sensor_adc_counts(), 1025.0, 9.81)


def test_estimator_puts_a_flow_count_offset_into_the_bias(model, profile):
    """The count reads 50 g too much (initial content error) at rest and neutral at 20 m:
    the offset is common to every reading, so it must end in the bias and the net buoyancy
    estimate stay near 0 (a 50 g error would be a 0.35 m/s terminal velocity). 3 g: about
    one flow pulse."""
    plant = Plant(profile, initial_depth_m=20.0, seed=6)
    est = DepthEstimator(model=model, initial_depth_m=20.0,
                         initial_water_mass_kg=model.neutral_water_mass_kg + 0.05)
    tr = PressureTransducer.from_profile(profile)
    lsb = tr.depth_per_count_m(1025.0, 9.81)
    for _ in range(900):
        s = plant.step(PERIOD_S, ActuatorCommand())
        est.predict(PERIOD_S, 0.0)
        est.update_depth(_pressure_depth(plant, tr), lsb**2 / 12 + 0.08**2)
        est.update_water_mass(s.water_mass_kg + 0.05, 2.5e-3)
    assert abs(est.state.net_buoyancy_kg) < 0.003
    assert est.state.buoyancy_bias_kg == pytest.approx(-0.05, abs=0.003)


@pytest.mark.parametrize("target_m", [30.0, 59.5])
def test_braked_approach_lands_with_one_step_and_stops_at_rest(target_m):
    """The hold's entry after a fast dive (hold.py, 4): from the first entry into the 0.5 m
    band until 2 s after the first fill pulse, the valves change state 3 times (the brake's
    drain closing, then the one timed fill that ends the braking; before: the output
    stage's on/off fills and a step sent at rest, 5-7 edges), and for 3 s after that pulse
    the vehicle moves slower than 8 mm/s (before: the step came once the vehicle was already
    rising, 15-30 mm/s at 30 m). 8 mm/s: the landing step is uncertain by a few grams (~5 %
    of its 40-110 g), which move the vehicle a few mm/s within 3 s (eq. 17). 59.5 m is the
    demo's second leg (30 m held 60 s first, the leg sent when that hold is done: a
    controller that has learnt the vehicle, its dive starting behind the drain path's
    proof)."""
    if target_m < 40.0:
        run = run_scenario(Scenario("land", 0.0, target_m, hold_s=0.0), "cascaded_pid",
                           duration_s=85.0)
        after_s = 0.0
    else:
        legs = LegSequence([(30.0, 60.0), (60.0, 1e6)])
        run = simulate([], 260.0, Scenario("land", 0.0, 30.0), "cascaded_pid", script=legs)
        after_s = legs.starts[1]
    t = run.t_s
    i0 = int(np.argmax((np.abs(run.depth_m - target_m) <= 0.5) & (t >= after_s)))
    fill, drain = run.fill_valve[i0:] > 0.5, run.drain_valve[i0:] > 0.5
    ends = np.flatnonzero(fill[:-1] & ~fill[1:])
    assert ends.size >= 1
    i_end = i0 + int(ends[0]) + 1
    n = int(np.searchsorted(t, t[i_end] + 2.0)) - i0
    edges = int(np.sum(fill[1:n] != fill[:n - 1]) + np.sum(drain[1:n] != drain[:n - 1]))
    assert edges == 3
    after = slice(i_end, int(np.searchsorted(t, t[i_end] + 3.0)))
    assert np.max(np.abs(run.true_velocity_mps[after])) < 0.008


def test_the_landing_leaves_the_vehicle_at_rest_within_the_periods_quantum():
    """The landing's step is sent at the control period nearest to its ideal instant, for
    the pulse's real start (hold.step_latency_s: 0 here, as in the simulated graph): the
    speed left when its ramp ends is then the estimate's error plus at most half a period's
    deceleration (|a| dt / 2 = 1.4 mm/s at 30 m with ~110 g of braking buoyancy). The mean
    true speed 1-3 s after the pulse, four noise seeds, < 3 mm/s (sent at the first period
    past a 0.15 s latency instead, it was +4 to +5 mm/s: the vehicle still sinking)."""
    left = []
    for seed in (1, 2, 3, 4):
        run = run_scenario(Scenario("land", 0.0, 30.0, hold_s=0.0, seed=seed),
                           "cascaded_pid", duration_s=80.0)
        t = run.t_s
        i0 = int(np.argmax(np.abs(run.depth_m - 30.0) <= 0.5))
        fill = run.fill_valve[i0:] > 0.5
        i_end = i0 + int(np.flatnonzero(fill[:-1] & ~fill[1:])[0]) + 1
        after = (t >= t[i_end] + 1.0) & (t <= t[i_end] + 3.0)
        left.append(float(np.mean(run.true_velocity_mps[after])))
    assert max(abs(w) for w in left) < 0.003, left


@pytest.mark.parametrize("seed", [1, 4])
def test_a_long_steps_water_enters_the_estimate_as_it_flows(seed):
    """The landing's ~110 g at 30 m runs 1.7 s through the fill valve (vbs_control.step_ramp):
    through the pulse the estimate's net buoyancy stays within 10 g of the plant's (one
    period of the pulse's 68 g/s flow, 7 g, plus the estimate's own grams). Added at once
    when the driver reported the step, it was ~103 g ahead, then pulled back by the count a
    period late."""
    run = run_scenario(Scenario("land", 0.0, 30.0, hold_s=0.0, seed=seed), "cascaded_pid",
                       duration_s=80.0)
    i0 = int(np.argmax(np.abs(run.depth_m - 30.0) <= 0.5))
    fill = run.fill_valve[i0:] > 0.5
    a = i0 + int(np.argmax(fill))
    b = i0 + int(np.flatnonzero(fill[:-1] & ~fill[1:])[0]) + 1
    assert run.t_s[b] - run.t_s[a] > 1.0                       # a long pulse
    err = (run.est_net_buoyancy_kg - run.net_buoyancy_kg)[a:b + 1]
    assert np.max(np.abs(err)) < 0.010, np.max(np.abs(err))


def test_a_pulses_ramp_starts_at_the_drivers_flow_start_and_a_late_report_catches_up():
    """vbs_control.step_ramp: each new pulse the driver reports (its count) flows from the
    driver's flow start (+ the link's latency) over its flow duration; what the estimate's
    time has passed goes in at once, the rest by period; a repeated report adds nothing, and
    the first report only sets the count (a pulse before this controller is the count's)."""
    ledger = StepLedger()
    assert ledger.pulse(PulseReport(3, 0.05, 5.0, 0.5), 0.0, 5.0) == 0.0   # first: count
    # a 1 s pulse of 0.1 kg flowing from 10.0, reported at the estimate's 10.0
    assert ledger.pulse(PulseReport(4, 0.1, 10.0, 1.0), 0.0, 10.0) == pytest.approx(0.0)
    assert ledger.pulse(PulseReport(4, 0.1, 10.0, 1.0), 0.0, 10.1) == 0.0   # the same one
    assert ledger.ramp.due_kg(10.1) == pytest.approx(0.01)
    assert ledger.ramp.between_kg(10.1, 10.6) == pytest.approx(0.05)          # nothing taken
    assert ledger.ramp.due_kg(10.6) == pytest.approx(0.05)
    # the next one (a proof's drain, 0.5 s) reported late, the estimate already 0.05 s into
    # it with a 0.1 s latency: the last pulse's rest and the passed share go in at once
    left = ledger.pulse(PulseReport(5, -0.02, 20.85, 0.5), 0.1, 21.0)
    assert left == pytest.approx(0.04 + -0.02 * 0.05 / 0.5)
    assert ledger.ramp.due_kg(21.5) == pytest.approx(-0.02 * 0.45 / 0.5)
    assert ledger.ramp.due_kg(30.0) == 0.0


def test_a_step_held_back_for_the_proof_is_planned_again_for_the_speed_the_proof_gave(model):
    """vbs_control.step_ramp.StepLedger / HoldRegulator.amend_step_kg: a crossing's fill
    step, held by the driver behind the drain path's proof, waits while the proof drains
    18 g; the vehicle, rising at 8 mm/s at the setpoint, gains speed meanwhile. The step
    planned again at the end of the drain (the refill about to put the 18 g back) stops the
    vehicle within the band (eq. 17-18 integrated from the refill's middle with the new
    buoyancy); the step planned before the proof does not."""
    hold = HoldRegulator(model, HoldConfig(band_m=0.1))
    hold.step_mode = True
    z, target, water = 29.995, 30.0, model.neutral_water_mass_kg
    e0, w0, b0 = z - target, -0.008, -0.001       # rising past the setpoint, 1 g light
    b_limits = (-0.5, 0.5)
    res = hold.cfg.step_resolution_kg
    b_plan = hold.planned_buoyancy_kg(e0, w0, b0, res, hold.max_buoyancy_kg(
        hold.resolution_kg(z, water, 0.1)))
    step_before = b_plan - b0
    assert hold.stop_error_m(e0, w0, b0 + step_before) >= -0.1 - 1e-3   # it was right then
    # the proof: 18 g out for 0.6 s until the refill's middle (drain, settle, judge, refill)
    drained, t_proof = 0.018, 0.6
    a = model.acceleration_mps2(w0, b0 - drained)
    w1, e1 = w0 + a * t_proof, e0 + (w0 + 0.5 * a * t_proof) * t_proof
    amended = hold.amend_step_kg(target + e1, w1, b0 - drained, water - drained, target, 0.1,
                                 b_limits, drained, 0.0)
    assert amended is not None and amended > step_before + 0.001
    # from the refill's middle: the old step falls short of the band, the new one holds it
    assert hold.stop_error_m(e1, w1, b0 + step_before) < -0.1
    tau = 0.5 * hold.step_duration_s(drained, z, water) + 0.1     # amend_step_kg's horizon
    w2 = w1 + model.acceleration_mps2(w1, b0 - drained) * tau
    e2 = e1 + 0.5 * (w1 + w2) * tau
    assert hold.stop_error_m(e2, w2, b0 + amended) >= -0.1 - 1e-3


def test_the_ledger_amends_a_held_step_until_the_driver_reports_it_done():
    """StepLedger: a step sent waits; a pulse the driver reports meanwhile is not ours (the
    proof's drain: its water is coming back in the refill); the step may be amended until
    the driver's last_step_id says it is done, then amendments change nothing."""
    ledger = StepLedger()
    ledger.driver_step(0)
    ledger.pulse(PulseReport(1, 0.0, 0.0, 0.0), 0.0, 0.0)        # sets the count
    ledger.send(0.004)
    assert ledger.pending and ledger.held_back(10.0) is None     # no proof: not held
    ledger.pulse(PulseReport(2, -0.018, 10.0, 0.3), 0.0, 10.0)   # the proof's drain
    coming, left = ledger.held_back(10.1)
    assert coming == pytest.approx(0.018) and left == pytest.approx(0.2)
    ledger.amend(0.007)
    assert (ledger.step_id, ledger.mass_kg) == (1, 0.007)       # same id, new mass
    ledger.driver_step(1)                                        # done in the refill
    ledger.pulse(PulseReport(3, 0.025, 10.6, 0.35), 0.0, 10.6)
    assert not ledger.pending and ledger.held_back(11.0) is None
    ledger.amend(0.002)
    assert ledger.mass_kg == 0.007
