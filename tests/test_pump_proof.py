"""The drain path's proof and the dry-pulse detector (vbs_drivers.pump_proof, issue 10) on the
driver core against the real plant (tests/pump_rig.py: vbs_sim's Plant behind the Uno twin,
faults through vbs_sim.faults): a healthy pump passes at 5/30/60 m at several fills; a dead
pump and a drain valve stuck closed fail it, fire pump_no_flow and leave the fill refused;
the surface's first dive fills to neutral unproven; an empty tank is no false alarm; a
closed-loop dive with holds fires nothing; a pump failure in a settled hold strands the
vehicle near neutral instead of letting the next leg's fill make it heavy."""
from __future__ import annotations

import pytest
from driver_rig import FRAME_S, PROFILE, LoopController, Rig, fill, step_request
from vbs_drivers.allocator import BallastRequest, Mode
from vbs_drivers.backends.base import LinkHealth
from vbs_drivers.failsafes import PUMP_NO_FLOW
from vbs_drivers.pump_proof import PUMP_PROOF
from vbs_sim.faults import DRAIN_VALVE_STUCK_CLOSED, PUMP_FAILURE

IDLE = BallastRequest(Mode.IDLE)
PULSE_KG = 1.0e-3 / PROFILE.sensor.flow.pulses_per_litre * PROFILE.sea.density_kgpm3
NEUTRAL_KG = PROFILE.neutral_water_mass_kg
DEAD_PATH = (PUMP_FAILURE, DRAIN_VALVE_STUCK_CLOSED)


def diag(rig: Rig, name: str):
    statuses = rig.core.diagnostics(LinkHealth("sim", True, "streaming"))
    return next(d for d in statuses if d.name == name)


@pytest.mark.parametrize("depth_m", [5.0, 30.0, 59.5])
@pytest.mark.parametrize("water_kg", [1.0, 2.5, 4.0])
def test_a_healthy_pump_passes_the_proof_at_depth_at_several_fills(depth_m, water_kg):
    rig = Rig(depth_m, water_kg)
    rig.step(IDLE)
    rig.core.proof.want(rig.t_s)
    rig.run(3.0, IDLE)
    stats = rig.core.proof.stats
    assert (stats.proofs, stats.passed, stats.failed) == (1, 1, 0), stats.last_verdict
    assert rig.core.proof.proven(rig.t_s) and not rig.core.failsafe_active
    # what it costs: ~8 flow pulses (18 g, more with the open valve's flow) out, then put
    # back: the plant's water within a pulse or two of where it was; 1.5 kg heavy at
    # 59.5 m the no-return interlock refuses the refill (the vehicle stays lighter)
    if depth_m > 59.0 and water_kg > NEUTRAL_KG:
        assert any("not put back (no_return)" in e for _, e in rig.events)
        assert water_kg - rig.plant.state.water_mass_kg > 6 * PULSE_KG
    else:
        assert 6 * PULSE_KG < stats.refilled_kg < 20 * PULSE_KG, stats.refilled_kg
        assert abs(water_kg - rig.plant.state.water_mass_kg) < 2.5 * PULSE_KG
    assert rig.core.proof.state == "idle"



@pytest.mark.parametrize("depth_m", [30.0, 59.5])
def test_the_controllers_estimate_follows_the_proofs_pulses(depth_m):
    """The proof's drain and refill are timed pulses the driver reports (ActuatorState
    pulses_started, pulse_mass_kg, pulse_flow_*; vbs_control.step_ramp): the depth
    controller's net buoyancy estimate follows the plant's through them within 1 g (the
    flow count alone: 2-4.5 g behind, a period late), and after them it is within 1 g of
    the plant's although the count, its flow reversed twice, ends up to 2 pulses (4.6 g)
    off (it had 2-4.5 g: a hold then chases the difference). Three noise seeds."""
    for seed in (1, 2, 3):
        rig = Rig(depth_m, NEUTRAL_KG, seed=seed)
        ctl = LoopController()                           # idle: the estimator runs
        rig.run(20.0, controller=ctl)
        rig.core.proof.want(rig.t_s)
        est0 = ctl.loop.estimator.state.net_buoyancy_kg
        plant0 = rig.plant.state.net_buoyancy_kg
        worst = 0.0
        for _ in range(30):
            plant_kg = rig.plant.state.net_buoyancy_kg   # at the frame's time
            rig.step(controller=ctl)
            est_kg = ctl.loop.estimator.state.net_buoyancy_kg
            worst = max(worst, abs((est_kg - est0) - (plant_kg - plant0)))
        assert rig.pulses_sent == 2 and rig.core.proof.stats.passed == 1
        assert worst < 0.001, (seed, worst)
        db_error = ctl.loop.estimator.state.net_buoyancy_kg - rig.plant.state.net_buoyancy_kg
        assert abs(db_error) < 0.001, (seed, db_error)
        # a hold's gram steps after it, each moving the count a pulse or not (and the count
        # reversing): the estimate stays within 2 g of the plant's dB (it was 4-7 g: the
        # count's offset, left in the water, became news at the next pulse counted)
        worst = 0.0
        for step_id, mass_kg in enumerate((0.002, -0.002, 0.003), start=1):
            def drive(r, out, m=mass_kg, i=step_id, c=ctl):
                c(r, out)                                # the estimate; our own steps
                return step_request(m, i)
            for _ in range(30):
                plant_kg = rig.plant.state.net_buoyancy_kg
                rig.step(controller=drive)
                est_kg = ctl.loop.estimator.state.net_buoyancy_kg
                worst = max(worst, abs(est_kg - plant_kg))
        assert rig.pulses_sent == 5
        assert worst < 0.002, (seed, worst)

@pytest.mark.parametrize("depth_m", [30.0, 59.5])
def test_a_fill_step_past_neutral_waits_for_the_proof_and_is_then_done_whole(depth_m):
    """A hold's 5 g step from 1 g light, no drain in the last validity_s: the step waits
    (not done, no partial step) while the driver proves the drain path, then goes whole in
    the proof's refill pulse (two pulses in all, not three: two valve edges fewer): the
    plant ends 5 g heavier than it was, as the step's report says."""
    rig = Rig(depth_m, NEUTRAL_KG - 0.001)
    rig.step(IDLE)
    before = rig.plant.state.water_mass_kg
    out = rig.step(step_request(0.005, 1))
    assert out.actuators.last_step_id == 0             # pending behind the proof
    rig.run(4.0, step_request(0.005, 1))
    stats, act = rig.core.proof.stats, rig.core.allocator.status
    assert (stats.proofs, stats.passed) == (1, 1), stats.last_verdict
    assert act.last_step_id == 1 and act.last_step_mass_kg == pytest.approx(0.005, rel=0.05)
    assert rig.pulses_sent == 2                          # the proof's drain, refill + step
    moved = rig.plant.state.water_mass_kg - before
    assert moved == pytest.approx(0.005, abs=1.2 * PULSE_KG)   # the proof's refill: a count


@pytest.mark.parametrize("depth_m", [30.0, 59.5])
def test_a_hold_step_a_few_grams_past_neutral_goes_on_a_recent_drain(depth_m):
    """pump_proof's "few grams on an older proof": a hold's drain step proves the path; 15 s
    later (past validity_s) a fill step that ends 4 g past neutral goes at once at 30 m (the
    drain is within small_validity_s; no proof: two valve edges and ~15 J fewer), while at
    59.5 m (within small_excess_margin_m of the rated depth) it waits for the proof as
    before; past small_validity_s it waits at 30 m too."""
    rig = Rig(depth_m, NEUTRAL_KG - 0.001)
    rig.step(IDLE)
    rig.run(3.0, step_request(-0.01, 1))                # the hold's drain: a refresh
    proof = rig.core.proof
    assert proof.stats.refreshed >= 1 and proof.stats.proofs == 0
    rig.run(15.0, IDLE)
    assert not proof.proven(rig.t_s)
    before = rig.plant.state.water_mass_kg
    rig.run(4.0, step_request(0.015, 2))                # to ~4 g past neutral
    act = rig.core.allocator.status
    assert act.last_step_id == 2 and act.last_step_mass_kg == pytest.approx(0.015, rel=0.05)
    if depth_m < 55.0:
        assert proof.stats.proofs == 0 and rig.pulses_sent == 2     # the two steps only
    else:
        assert (proof.stats.proofs, proof.stats.passed) == (1, 1)   # as before
    assert rig.plant.state.water_mass_kg - before == pytest.approx(0.015, abs=1.2 * PULSE_KG)
    if depth_m < 55.0:                                  # 120 s on: the drain is too old
        rig.run(3.0, step_request(-0.015, 3))
        rig.run(125.0, IDLE)
        rig.run(4.0, step_request(0.015, 4))
        assert proof.stats.proofs == 1


def test_at_the_rated_depth_the_proof_passes_and_leaves_its_grams_out():
    rig = Rig(60.0, NEUTRAL_KG)
    rig.step(IDLE)
    rig.core.proof.want(rig.t_s)
    rig.run(3.0, IDLE)
    stats = rig.core.proof.stats
    assert stats.passed == 1 and stats.refilled_kg == 0.0      # rated_depth: no fill at 60 m
    assert NEUTRAL_KG - rig.plant.state.water_mass_kg > 6 * PULSE_KG     # lighter: safe
    assert any("not put back (rated_depth)" in e for _, e in rig.events)


@pytest.mark.parametrize("fault", DEAD_PATH)
@pytest.mark.parametrize("depth_m", [30.0, 59.0])
def test_a_dead_drain_path_fails_the_proof_fires_pump_no_flow_and_refuses_the_fill(
        fault, depth_m):
    rig = Rig(depth_m, NEUTRAL_KG)
    rig.fault(fault)
    rig.run(6.0, fill(0.07))
    proof = rig.core.proof
    assert proof.stats.failed == 2 and proof.dead, proof.stats
    assert PUMP_NO_FLOW in rig.core.monitor.latched
    assert "drain path dead" in rig.core.monitor.latched[PUMP_NO_FLOW].detail
    # the fill never went past neutral (the plant's water, within one flow pulse)
    assert rig.plant.state.water_mass_kg <= NEUTRAL_KG + PULSE_KG
    status = diag(rig, "vbs_driver: pump_proof")
    assert status.level == 2 and "drain path dead" in status.message
    ok, msg = rig.core.clear_failsafe()                 # the condition is still present
    assert not ok and PUMP_NO_FLOW in msg
    out = rig.run(2.0, fill(0.07))                       # ascending: never a fill
    assert out.command.command.fill_valve_open is False
    assert rig.plant.state.water_mass_kg <= NEUTRAL_KG + PULSE_KG


def test_the_first_dive_fills_to_neutral_unproven_and_proves_at_the_surface():
    rig = Rig(0.0, 0.1)                                  # near empty, light at the surface
    rig.run(40.0, fill(0.09), until=lambda r, o: r.plant.state.water_mass_kg > 2.7)
    stats = rig.core.proof.stats
    assert rig.plant.state.water_mass_kg > 2.7 and not rig.core.failsafe_active
    assert (stats.proofs, stats.passed) == (1, 1), stats.last_verdict
    assert "by the open valve alone" in stats.last_verdict   # the passive flow counted


def test_a_drain_valve_stuck_closed_at_the_surface_stops_the_first_dive_at_neutral():
    rig = Rig(0.0, 2.3)
    rig.fault(DRAIN_VALVE_STUCK_CLOSED)
    rig.run(12.0, fill(0.09))
    assert PUMP_NO_FLOW in rig.core.monitor.latched, rig.core.proof.stats
    # a rate fill stops at the first frame past the ceiling: one frame of 0.09 kg/s over
    assert rig.plant.state.water_mass_kg <= NEUTRAL_KG + 0.09 * FRAME_S + PULSE_KG


@pytest.mark.parametrize("depth_m", [0.0, 30.0])
@pytest.mark.parametrize("estimate_kg, true_kg", [(0.02, 0.02), (0.06, 0.0)])
def test_draining_an_empty_tank_is_no_false_alarm(depth_m, estimate_kg, true_kg):
    rig = Rig(depth_m, true_kg, params={"initial_water_mass_kg": estimate_kg})
    for i in range(1, 6):                      # the hold's drain steps, then a rate drain
        rig.run(2.0, step_request(-0.01, i))
    rig.run(5.0, BallastRequest(Mode.RATE, rate_kg_s=-0.05))
    assert not rig.core.failsafe_active, rig.core.failsafe_reason
    assert rig.core.proof.stats.dry == 0 and not rig.core.proof.dead


def test_two_dry_drain_steps_fire_pump_no_flow_and_small_steps_are_not_judged():
    for fault in (None, PUMP_FAILURE):
        rig = Rig(30.0, NEUTRAL_KG)
        rig.run(0.5, IDLE)
        if fault:
            rig.fault(fault)
        for i, mass in enumerate((-0.004, -0.004, -0.004), start=1):   # ~1.8 pulses each
            rig.run(2.0, step_request(mass, i))
        proof = rig.core.proof
        assert proof.stats.dry == 0 and not rig.core.failsafe_active
        rig.run(2.0, step_request(-0.01, 4))                 # ~4.4 pulses: judged
        if fault is None:
            assert proof.stats.dry == 0 and proof.proven(rig.t_s)
            continue
        assert proof.stats.dry == 1 and not proof.proven(rig.t_s)   # a fill now needs a proof
        assert not rig.core.failsafe_active                  # one dry pulse is not a verdict
        rig.run(2.0, step_request(-0.01, 5))
        assert PUMP_NO_FLOW in rig.core.monitor.latched


def _dive(rig: Rig, ctl: LoopController, legs: list[tuple[float, float]], fault_at_s=None,
          fault=None):
    """The legs [(start time [s], target [m])], the fault at fault_at_s."""
    pending = sorted(legs)

    def controller(r, out):
        while pending and r.t_s >= pending[0][0] - 1e-9:
            ctl.goal(pending.pop(0)[1], f"g{len(pending)}")
        if fault is not None and abs(r.t_s - fault_at_s) < FRAME_S / 2:
            r.fault(fault)
        return ctl(r, out)
    return controller


def test_a_closed_loop_dive_and_hold_fires_no_pump_no_flow():
    """From the surface at neutral (the first fill past it needs the proof) to 30 m and a
    minute's hold with the hold's gram steps both ways."""
    rig, ctl = Rig(0.0, NEUTRAL_KG), LoopController()
    limited, water = [], []
    controller = _dive(rig, ctl, [(0.0, 30.0)])
    for _ in range(int(130.0 / FRAME_S)):
        limited.append(rig.step(controller=controller).actuators.limited_by)
        water.append(rig.plant.state.water_mass_kg)
    stats = rig.core.proof.stats
    assert rig.core.monitor.fired_count == {} and not rig.core.failsafe_active
    assert stats.failed == 0 and stats.dry == 0 and stats.passed >= 1, stats
    assert PUMP_PROOF in limited                                     # it did have to prove
    first_proof = limited.index(PUMP_PROOF)                         # ... before going heavy
    assert max(water[:first_proof + 1]) <= NEUTRAL_KG + 0.001, max(water[:first_proof + 1])
    assert ctl.loop.phase == "hold" and abs(rig.plant.state.depth_m - 30.0) < 0.5


@pytest.mark.parametrize("fault", DEAD_PATH)
def test_a_dead_drain_path_in_a_settled_hold_strands_the_vehicle_near_neutral(fault):
    """The fault matrix's hold30 in process: the drain path dies mid-hold at 30 m, the next
    leg (59.5 m) asks to fill heavy; before the proof its fill valve sank the vehicle to
    ~166 m."""
    rig, ctl = Rig(30.0, NEUTRAL_KG), LoopController()
    # the leg 15 s after the fault: past the proof's 10 s validity (a fault within it of
    # the leg's start is not caught before the fill: pump_proof's "Exposure")
    controller = _dive(rig, ctl, [(0.0, 30.0), (65.0, 59.5)], 50.0, fault)
    rig.run(50.0, controller=controller)
    water_at_fault = rig.plant.state.water_mass_kg
    rig.run(90.0, controller=controller)
    assert PUMP_NO_FLOW in rig.core.monitor.latched
    assert rig.plant.state.water_mass_kg <= water_at_fault + 0.005   # no fill went through
    # near neutral: the grams it had at the fault drift it metres in the 90 s, not 130 m
    assert rig.max_depth_m < 40.0, (rig.max_depth_m, water_at_fault)


def test_a_drain_path_dead_under_the_few_grams_costs_about_a_metre_then_the_weight():
    """What the few grams give away (pump_proof's docstring): the pump dies in a 50 m hold
    (the deepest the allowance is given: rated 60 m less 5 m); the hold's next fill goes a
    couple of grams past neutral without a proof, the vehicle sinks out of the hold and the
    transit's drain finds the path dead: the drop weight goes about a metre below the hold
    (with a proof for every fill past neutral: 0.1-0.2 m), never near the rated depth."""
    rig, ctl = Rig(50.0, NEUTRAL_KG), LoopController()
    ctl.goal(50.0, "g")
    deepest = 0.0
    for _ in range(int(250.0 / FRAME_S)):
        if abs(rig.t_s - 40.0) < FRAME_S / 2:
            rig.fault(PUMP_FAILURE)
        rig.step(controller=ctl)
        deepest = max(deepest, rig.plant.state.depth_m)
    print(f"deepest {deepest:.2f} m, released: {rig.core.drop_weight.reason}")
    assert rig.plant.drop_weight_released and rig.core.drop_weight.reason == "dead_drain"
    assert deepest < 50.0 + 1.5 and deepest < PROFILE.limits.rated_depth_m - 5.0 + 1.5
    assert rig.plant.state.depth_m < 45.0                 # on its way up
