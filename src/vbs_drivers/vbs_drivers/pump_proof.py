"""The drain path's proof (issue 10): the driver lets the tank fill past the neutral water only
while the drain path (drain pump + drain valve) has recently been seen moving water out. No
ROS in here; the driver core calls it per telemetry frame and per timed pulse.

Why: below the few metres where the tank's air (Boyle, eq. 4) is above the sea pressure,
the pump is the only way to put water out. A pump or drain valve that fails while the vehicle
holds near neutral is harmless until the fill valve, which needs no pump, makes the vehicle
heavy; then nothing can bring it back (README, "The fault matrix"). So:

- **Ceiling.** Without a valid proof, fills may take the (flow-count) water up to the
  neutral water + ``unproven_excess_kg``: the ``pump_unproven`` interlock refuses fills within
  one frame's fill of it (interlocks.PROOF_FRAME_FILL_KG); a mass step past it waits for the
  proof and is then done whole, in the proof's refill pulse (vbs_drivers.allocator). The surface's first dive fills from a
  light vehicle up to neutral unproven; an empty tank is never asked to prove anything.
- **A few grams on an older proof.** Above the rated depth less ``small_excess_margin_m``
  a fill may also end up to ``small_excess_kg`` (10 g) past the ceiling while the last
  proof or pump drain is at most ``small_validity_s`` (120 s) old and no pulse has been
  judged failed or dry since: a depth hold's limit cycle fills past neutral by a few grams
  about once a minute, 20-40 s after its last drain, and a proof for each cost two valve
  edges (a third of the 30 m hold's) and a pump run against the head. What it gives away:
  a drain path that died since leaves the vehicle at most 10 g heavy (0.05 m/s at most,
  eq. 15): it sinks out of the hold (``hold.exit_error_m``, 1 m, ~30 s), the transit's
  drain finds the path dead (``pump_no_flow``) and the drop weight goes ~1.1 m below the
  hold (31.1 / 51.1 m from 30 / 50 m; a proof for each fill: 30.1-30.2 m): the margin
  keeps that above the rated depth (the 59.5 m hold proves every fill past neutral, as
  before). Rate fills still stop a frame's fill below that ceiling.
- **Validity.** A proof holds ``validity_s`` (10 s). Any drain with the pump running that
  moved more flow pulses than the passive flow alone would have (``passive_rate_kg_s`` of
  the open drain path, which at the surface pushes water out without the pump) refreshes
  it: a controller's drain, a hold's drain step, an emergency drain. A fill it allowed is
  not cut for a new proof while it keeps moving water (``FILL_GRACE_S`` from its last
  frame): once heavy, a dead drain path loses the vehicle whatever a later proof says, so
  what counts is the proof when the fill starts going past neutral.
- **Proof.** A fill refused by ``pump_unproven`` asks for a proof (``want``): the driver holds
  (``limited_by = pump_proof``), waits for the valves to close and settle, and sends ONE
  timed drain pump pulse (protocol 2 ``U``, the Uno times it) at the pump's top voltage
  (the largest flow over the passive one, the shortest pulse), sized so that the pump curve
  (vbs_sim.pump, section 4.2) at the present head, sea - tank air, moves ``pulses`` flow
  pulses beyond the passive flow: 8 pulses are ~18 g (2.3 g a pulse), 0.2 s at the surface,
  0.3 s at 30 m, 1.1 s at 60 m, then puts the counted water back (one fill pulse sized as a
  mass step; a failed proof leaves the vehicle that much lighter). It passes when the Uno's count over the pulse reaches the
  passive expectation + ``pass_fraction`` x ``pulses`` (4 of 8 at depth, where the passive
  flow is nil: a pump at half the model's flow still passes; at the surface with the neutral
  2.5 kg, 9.6 of the 13.6 expected, while an open drain valve alone gives 5.6).
- **Dry pulses.** Every other timed drain pump pulse (the hold's mass steps) that the pump
  curve expects to move at least ``dry_min_pulses`` with no passive flow expected (< 0.5
  pulse), and with water to move, is judged too: one that moves none is dry. A pulse is
  judged at the first frame after the Uno reports it finished (``pulse_state``), or
  ``judge_timeout_s`` after its nominal end; one cancelled by a non-idle command is not.
- **Verdict.** A failed proof or a dry pulse ends the proof's validity at once; ``dry_pulses``
  (2) of them in a row judge the drain path dead (``dead``: the reason): the failsafe
  monitor fires ``pump_no_flow`` with it (vbs_drivers.failsafes) and keeps the condition
  present until a pump drain moves water again. Two, not one: a single short pulse can be
  misjudged (its last pulses counted late under load, the flow sensor's sub-pulse
  remainder, a pump curve that is off at a high head: at 60 m the head is 80 % of the
  shut-off), and while the path is unproven the fills are refused anyway, so waiting for a
  second verdict (~1-2 s) costs no safety.

Exposure: a drain path that fails within ``validity_s`` of its last proof (or drain), just
before a fill past neutral, is not caught before that fill; one that fails while the vehicle
is heavy (the fault matrix's descent cases) or holding a few grams heavy close to the rated
depth (its hold60 cases: 1-2 g sink 0.5 m in ~30 s) cannot be undone by any software: that
is the drop weight's job. What it costs: ~18 g out and back in (net within a pulse) and
~1 s before a fill goes past neutral when no drain moved water in the last ``validity_s``:
about once per descent leg, and in a hold only when its own drain steps did not refresh it.
"""
from __future__ import annotations

import math
from collections.abc import MutableSequence
from dataclasses import dataclass, field
from typing import Protocol

from vbs_sim.parameters import check_fields, param
from vbs_uno.protocol import PULSE_MS_MAX, VALVE_SETTLE_MS

from vbs_drivers.allocator import BallastRequest
from vbs_drivers.backends.base import Pulse
from vbs_drivers.interlocks import (
    NO_RETURN,
    PUMP_UNPROVEN,
    TANK_FULL,
    TankReading,
    blocked_directions,
    first_blocking,
)
from vbs_drivers.pulses import MS_PER_S, PulseSizer
from vbs_drivers.telemetry import FlowIntegrator, RawTelemetry

PUMP_PROOF = "pump_proof"       # limited_by while the driver holds for its proof pulse
IDLE, WANTED, RUNNING, REFILL = "idle", "wanted", "running", "refill"
RETRY_S = 5.0                   # [s] a proof that cannot be sized here is asked again after
FILL_GRACE_S = 1.0              # [s] a fill moving water under a valid proof keeps it this long
PASSIVE_NIL_PULSES = 0.5        # [pulses] a dry pulse is judged only below this passive flow


@dataclass(frozen=True, kw_only=True)
class PumpProofConfig:
    """The proof's choices (the driver node's ``pump_proof.*`` parameters)."""

    enabled: bool = param(True, doc="prove the drain path before fills past the ceiling, "
                                    "judge timed drain pulses")
    validity_s: float = param(10.0, "s", 1.0, 3600.0,
                              doc="a proof, or a pump drain that moved flow pulses, allows "
                                  "fills past the ceiling this long (and a fill it allowed "
                                  "while it moves water)")
    unproven_excess_kg: float = param(0.0, "kg", -5.0, 5.0,
                                      doc="ceiling without a valid proof: the neutral water "
                                          "+ this")
    pulses: float = param(8.0, "pulses", 1.0, 200.0,
                          doc="the proof pulse moves this many flow pulses beyond the passive "
                              "flow (pump curve at the present head, top voltage)")
    pass_fraction: float = param(0.5, "-", 0.05, 1.0,
                                 doc="it passes with the passive expectation + this x pulses "
                                     "counted")
    small_excess_kg: float = param(0.01, "kg", 0.0, 0.1,
                                   doc="fills may end this far past the ceiling on an older "
                                       "proof (0: off)")
    small_validity_s: float = param(120.0, "s", 1.0, 3600.0,
                                    doc="... while the last proof or pump drain is at most "
                                        "this old")
    small_excess_margin_m: float = param(5.0, "m", 0.0, 1000.0,
                                         doc="... and the depth is above the rated depth "
                                             "less this")
    dry_min_pulses: float = param(3.0, "pulses", 1.0, 200.0,
                                  doc="a timed drain pump pulse expected to move this many "
                                      "(no passive flow) that moves none is dry")
    dry_pulses: int = param(2, "-", 1, 10,
                            doc="failed proofs or dry pulses in a row: the drain path is "
                                "dead (pump_no_flow)")
    judge_timeout_s: float = param(2.0, "s", 0.1, 30.0,
                                   doc="a pulse the Uno never reported finished is judged "
                                       "this long after its nominal end")
    min_water_kg: float = param(0.05, "kg", 0.0, 10.0,
                                doc="judged only with this much water (and 3 sigma of the "
                                    "estimate) above the empty limit beyond the pulse's")

    def __post_init__(self) -> None:
        check_fields(self)


class PulseStarter(Protocol):
    """What the proof needs of the allocator (vbs_drivers.allocator.BallastAllocator)."""

    sizer: PulseSizer

    def start_pulse(self, pulse: Pulse, t_s: float | None, mass_kg: float) -> bool: ...

    def pending_fill_kg(self, request: BallastRequest | None) -> float: ...

    def complete_step(self, request: BallastRequest, moved_kg: float,
                      limited_by: str = "") -> None: ...

    @property
    def pulses_cancelled(self) -> int: ...


@dataclass
class _Watch:
    """A timed drain pump pulse being counted."""

    pulse: Pulse
    proof: bool                 # the driver's proof (else a controller's step)
    judged: bool                # a verdict will be given (a step may be too small)
    end_s: float                # [s] nominal end (settle phases included)
    expected: float             # [pulses] pump curve (+ passive) over the pulse
    passive: float              # [pulses] the open drain path alone
    threshold: float            # [pulses] a proof passes with at least this many
    depth_m: float
    pulse_kg: float             # [kg] the flow sensor's pulse
    cancelled_at_start: int     # the allocator's cancel count when it started
    counted: int = 0            # [pulses] drained so far
    seen_running: bool = False  # the Uno reported it running


@dataclass
class ProofStats:
    proofs: int = 0
    passed: int = 0
    failed: int = 0
    dry: int = 0                # dry controller pulses
    refreshed: int = 0          # pump drains that proved the path
    refilled_kg: float = 0.0    # [kg] put back after passed proofs
    last_verdict: str = ""


@dataclass
class DrainProof:
    """The proof's state; ``allocator`` is the driver's (pulses, the sizer's models); what it
    decides goes to ``events`` (the driver's log). ``flow`` arguments are the driver's
    flow count (its pulse mass, the water estimate's variance)."""

    config: PumpProofConfig
    allocator: PulseStarter
    neutral_water_mass_kg: float
    empty_water_mass_kg: float
    events: MutableSequence[str] = field(default_factory=list)
    proven_until_s: float = -math.inf
    small_until_s: float = -math.inf   # [s] the few grams' allowance (docstring) until then
    state: str = IDLE
    failures: int = 0           # failed proofs / dry pulses in a row
    dead: str = ""              # why the drain path is judged dead ('' = it is not)
    stats: ProofStats = field(default_factory=ProofStats)
    _watch: _Watch | None = None
    _retry_s: float = -math.inf
    _refill_kg: float = 0.0     # [kg] what the passed proof drained (its count), to put back
    _refill_end_s: float = math.nan
    _draining: bool = False     # the pump drained in the last frame
    _last_t_s: float = math.nan

    @property
    def ceiling_kg(self) -> float:
        """[kg] the water fills may reach without a valid proof."""
        return self.neutral_water_mass_kg + self.config.unproven_excess_kg

    def proven(self, t_s: float) -> bool:
        return t_s < self.proven_until_s

    def allowance_kg(self, t_s: float, water_mass_kg: float,
                     depth_m: float = math.nan) -> float:
        """[kg] water still allowed in (TankReading.proof_allowance_kg; inf: no limit);
        ``depth_m``: the valid depth reading (nan: none, no small excess)."""
        if not self.config.enabled or self.proven(t_s):
            return math.inf
        deepest = self.allocator.sizer.limits.rated_depth_m - self.config.small_excess_margin_m
        small = t_s < self.small_until_s and depth_m <= deepest
        return self.ceiling_kg + (self.config.small_excess_kg if small else 0.0) - water_mass_kg

    @property
    def forcing(self) -> bool:
        """The driver holds for the proof (wanted, or its pulse running)."""
        return self.state != IDLE

    def want(self, t_s: float) -> None:
        """A fill was refused by ``pump_unproven``: prove the drain path (once at a time;
        not while it is judged dead: a pump drain that moves water clears that)."""
        if (self.config.enabled and self.state == IDLE and not self.dead
                and not self.proven(t_s) and t_s >= self._retry_s):
            self.state = WANTED

    # -- sizing ---------------------------------------------------------------------------
    def _rates(self, reading: TankReading, voltage_v: float) -> tuple[float, float]:
        """(pump path, passive) drain rates at the reading [kg/s]: a running pump's path
        carries max(pump curve, passive flow) (vbs_sim.valves)."""
        sizer = self.allocator.sizer
        passive = sizer.passive_rate_kg_s(-1, reading.sea_pressure_pa,
                                          reading.tank_air_pressure_pa)
        return max(sizer.pump_rate_kg_s(-1, voltage_v, reading), passive), passive

    def _water_for(self, reading: TankReading, mass_kg: float, flow: FlowIntegrator) -> bool:
        """Water to drain for sure: the estimate less 3 sigma (an empty tank moves nothing)."""
        room = reading.water_mass_kg - self.empty_water_mass_kg
        return room >= mass_kg + max(self.config.min_water_kg, 3.0 * flow.water_std_kg)

    def _watch_for(self, pulse: Pulse, proof: bool, t_s: float, reading: TankReading,
                   flow: FlowIntegrator, depth_m: float) -> _Watch:
        run_s, pulse_kg = pulse.duration_ms / MS_PER_S, flow.model.pulse_mass_kg
        settle_s = 2.0 * VALVE_SETTLE_MS / MS_PER_S
        path, passive = self._rates(reading, pulse.voltage_v)
        expected = (path * run_s + passive * settle_s) / pulse_kg
        passive_n = passive * (run_s + settle_s) / pulse_kg
        extra = (path - passive) * run_s / pulse_kg
        judged = proof or (extra >= self.config.dry_min_pulses and passive_n < PASSIVE_NIL_PULSES
                           and self._water_for(reading, expected * pulse_kg, flow))
        return _Watch(pulse, proof, judged, t_s + run_s + settle_s, expected, passive_n,
                      passive_n + self.config.pass_fraction * self.config.pulses, depth_m,
                      pulse_kg, self.allocator.pulses_cancelled)

    def plan(self, reading: TankReading, flow: FlowIntegrator
             ) -> tuple[Pulse | None, float, str]:
        """(the proof pulse at ``reading``, its model water [kg, - drains], '') or
        (None, 0, why)."""
        values = (reading.water_mass_kg, reading.sea_pressure_pa, reading.tank_air_pressure_pa)
        if not all(math.isfinite(v) for v in values):
            return None, 0.0, "no valid estimate"
        v = self.allocator.sizer.limits.pump_max_voltage_v
        path, passive = self._rates(reading, v)
        if path - passive <= 0.0:
            return None, 0.0, "the pump cannot drain against this head"
        pulse_kg = flow.model.pulse_mass_kg
        ms = math.ceil(self.config.pulses * pulse_kg / (path - passive) * MS_PER_S)
        if ms > PULSE_MS_MAX:
            return None, 0.0, (f"{self.config.pulses:g} pulses need {ms} ms at {v:g} V here, "
                          f"more than one pulse ({PULSE_MS_MAX} ms)")
        mass = path * ms / MS_PER_S + passive * 2.0 * VALVE_SETTLE_MS / MS_PER_S
        if not self._water_for(reading, mass, flow):
            return None, 0.0, f"too little water to drain {mass * 1e3:.0f} g"
        return Pulse(-1, v, ms), -mass, ""

    def start(self, t_s: float, reading: TankReading, flow: FlowIntegrator,
              depth_m: float, owner: BallastRequest | None = None) -> None:
        """While wanted: the proof pulse, started through the allocator once the valves are
        closed and settled (the caller takes it with ``take_pulse``); after a passed proof,
        the refill pulse, which also carries the owner's request (``owner``) when that is
        the fill step the proof held back."""
        if self.state == REFILL:
            self._start_refill(t_s, reading, owner)
        if self.state != WANTED:
            return
        pulse, mass_kg, why = self.plan(reading, flow)
        if pulse is None:
            self.state, self._retry_s = IDLE, t_s + RETRY_S
            self.events.append(f"pump proof not possible here ({why}): fills past the "
                               "ceiling refused")
        elif self.allocator.start_pulse(pulse, t_s, mass_kg):   # else valves still closing
            self.state = RUNNING
            self.stats.proofs += 1
            self._watch = self._watch_for(pulse, True, t_s, reading, flow, depth_m)

    def _start_refill(self, t_s: float, reading: TankReading,
                      owner: BallastRequest | None) -> None:
        """Put back what a passed proof drained (one pulse sized as a mass step, through the
        fill direction's interlocks), so the controller sees no lasting disturbance; a fill
        step of the owner's that waited for the proof goes in the same pulse (reported done
        with its share, clipped last)."""
        if math.isfinite(self._refill_end_s):
            return                                     # running: on_frame ends it
        active = blocked_directions(self.allocator.sizer.limits, reading)   # (rated depth:
        # at 60 m the vehicle stays the proof's grams lighter)
        active.pop(PUMP_UNPROVEN, None)
        blocked = first_blocking(active, 1)
        lim = self.allocator.sizer.limits
        step_kg = 0.0 if blocked else self.allocator.pending_fill_kg(owner)
        room = {"": self._refill_kg + step_kg, NO_RETURN: reading.fill_allowance_kg,
                TANK_FULL: lim.tank_full_water_mass_kg - reading.water_mass_kg}
        clipped_by, mass = min(room.items(), key=lambda kv: kv[1])
        plan = None if blocked or mass <= 0.0 else self.allocator.sizer.size(mass, reading)
        if plan is None or plan.pulse is None:
            self.state = IDLE
            self.events.append(f"pump proof: {self._refill_kg * 1e3:.1f} g not put back "
                               f"({blocked or 'too small for a pulse'})")
        elif self.allocator.start_pulse(plan.pulse, t_s, plan.mass_kg):
            settle = 2 * VALVE_SETTLE_MS if plan.pulse.voltage_v > 0.0 else 0
            self._refill_end_s = t_s + (plan.pulse.duration_ms + settle) / MS_PER_S + 0.1
            refilled = min(plan.mass_kg, self._refill_kg)
            self.stats.refilled_kg += refilled
            if step_kg > 0.0:
                self.allocator.complete_step(owner, plan.mass_kg - refilled,
                                             clipped_by or plan.limited_by)

    def on_pulse(self, pulse: Pulse, t_s: float, reading: TankReading, flow: FlowIntegrator,
                 depth_m: float) -> None:
        """A pulse the allocator started for a controller's step: watch it if it drains with
        the pump (a proof pulse is watched already)."""
        if self._watch is not None and self._watch.pulse is pulse:
            return
        if pulse.direction < 0 and pulse.voltage_v > 0.0 and self.config.enabled:
            self._watch = self._watch_for(pulse, False, t_s, reading, flow, depth_m)

    # -- per frame ------------------------------------------------------------------------
    def on_frame(self, frame: RawTelemetry, flow: FlowIntegrator, sea_pressure_pa: float,
                 tank_air_pressure_pa: float) -> None:
        """Count the frame's drained flow pulses (the flow count's signed water of the frame,
        ``flow.last_moved_kg``; the pressures [Pa] absolute); refresh, judge. Call it before
        ``allowance_kg`` of the same frame."""
        t, pulse_kg, moved_kg = frame.stamp_s, flow.model.pulse_mass_kg, flow.last_moved_kg
        dt = min(max(t - self._last_t_s, 0.0), 1.0) if math.isfinite(self._last_t_s) else 0.1
        self._last_t_s = t
        drained = max(0, round(-moved_kg / pulse_kg)) if pulse_kg > 0.0 else 0
        pump_draining = frame.pump_direction < 0 and frame.pump_pwm > 0
        was, self._draining = self._draining, pump_draining
        if self.state == REFILL and t >= self._refill_end_s:
            self.state, self._refill_end_s = IDLE, math.nan
        w = self._watch
        event = ""
        if w is not None:
            w.counted += drained
            w.seen_running |= frame.pulse_state != 0
            if self.allocator.pulses_cancelled != w.cancelled_at_start:
                self._end_watch()                     # a non-idle command cancelled it
            elif (w.seen_running and frame.pulse_state == 0) or \
                    t >= w.end_s + self.config.judge_timeout_s:
                event = self._judge(w, t)
        if moved_kg > 0.0 and self.proven(t):     # one fill is not cut for a new proof
            self.proven_until_s = max(self.proven_until_s, t + FILL_GRACE_S)
        if (w is None or not w.proof) and drained and (pump_draining or was):
            passive = self.allocator.sizer.passive_rate_kg_s(
                -1, sea_pressure_pa, tank_air_pressure_pa) * dt / pulse_kg   # over the frame
            if drained >= passive + 1.0:
                event = self._refresh(t, f"a pump drain moved {drained} flow pulses") or event
        if event:
            self.events.append(event)

    def _end_watch(self) -> None:
        if self._watch is not None and self._watch.proof:
            self.state = IDLE
        self._watch = None

    def _refresh(self, t_s: float, why: str) -> str:
        self.proven_until_s = t_s + self.config.validity_s
        self.small_until_s = t_s + self.config.small_validity_s
        self.stats.refreshed += 1
        was_dead, self.dead, self.failures = self.dead, "", 0
        return f"drain path proven again: {why}" if was_dead else ""

    def _judge(self, w: _Watch, t_s: float) -> str:
        self._end_watch()
        what = (f"{'proof' if w.proof else 'drain step'} pulse {w.pulse.duration_ms} ms at "
                f"{w.pulse.voltage_v:.1f} V, {w.depth_m:.1f} m: {w.counted} flow pulses "
                f"counted, {w.expected:.1f} expected ({w.passive:.1f} by the open valve "
                "alone)")
        if not w.judged:
            return ""
        if w.proof and w.counted >= w.threshold:
            self.stats.passed += 1
            self.stats.last_verdict = f"passed: {what}"
            self._refresh(t_s, what)
            self.state, self._refill_kg = REFILL, w.counted * w.pulse_kg
            return ""
        if not w.proof and w.counted > 0:
            return ""
        if w.proof:
            self.stats.failed += 1
        else:
            self.stats.dry += 1
        self.failures += 1
        self.proven_until_s = self.small_until_s = -math.inf
        self.stats.last_verdict = f"{'failed' if w.proof else 'dry'}: {what}"
        if self.failures >= self.config.dry_pulses and not self.dead:
            self.dead = (f"drain path dead: {self.failures} drain pulses in a row moved "
                         f"no water (last: {what}); fills past neutral refused")
            return self.dead
        return f"pump proof: {self.stats.last_verdict}; fills past the ceiling refused"

    def status(self, t_s: float, water_mass_kg: float, allowance_kg: float | None = None
               ) -> tuple[int, str, dict[str, str]]:
        """(0 OK / 1 WARN / 2 ERROR, message, values) for /diagnostics; ``allowance_kg``: the
        frame's (its depth decides the few grams), else the ceiling's alone."""
        left = self.proven_until_s - t_s
        if allowance_kg is None:
            allowance_kg = self.allowance_kg(t_s, water_mass_kg)
        values = {"proven_for_s": f"{max(left, 0.0):.1f}", "state": self.state,
                  "small_excess_for_s": f"{max(self.small_until_s - t_s, 0.0):.1f}",
                  "ceiling_kg": f"{self.ceiling_kg:.4f}",
                  "allowance_kg": f"{allowance_kg:.4f}",
                  "failures_in_a_row": str(self.failures), "proofs": str(self.stats.proofs),
                  "passed": str(self.stats.passed), "failed": str(self.stats.failed),
                  "dry_pulses": str(self.stats.dry), "refreshed": str(self.stats.refreshed),
                  "last_verdict": self.stats.last_verdict, "enabled": str(self.config.enabled)}
        if self.dead:
            return 2, self.dead, values
        if not self.config.enabled:
            return 0, "disabled", values
        if self.proven(t_s):
            return 0, f"drain path proven for {left:.0f} s more", values
        if allowance_kg <= 0.0:
            return 1, "drain path unproven: fills past neutral wait for a proof", values
        return 0, "drain path unproven (below the ceiling: fills allowed)", values
