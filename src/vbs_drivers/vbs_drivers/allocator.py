"""Ballast allocator: a BallastCommand (mode, rate, target mass) -> pump and valve command.

Pipeline of one ``allocate`` call:
1. validate the request (unknown mode, NaN/inf, out-of-range values are *rejected*, counted,
   and the last accepted request stays in force; nothing is silently clipped);
2. turn the mode into a wanted water mass rate [kg/s] (+ fills);
3. interlocks (tank full/empty, rated depth, pump pressure limit) may forbid the direction;
4. the pump's flow range at the present head: above the 14 V flow the rate is clipped
   (reported as ``pump_max_flow``); below the 9 V flow the pump cannot run slower, so a
   deadband applies: under ``min_flow_deadband_fraction`` of the 9 V flow the pump stays off,
   above it the pump runs at 9 V (reported as ``pump_min_flow``); TARGET_MASS runs at 9 V
   until the mass is within ``target_mass_tolerance_kg``. The controller sees both
   through ``limited_by`` for its anti-windup;
5. flow -> voltage through the pump curve inverse (``Pump.voltage_for_flow``), always within
   [pump_min_voltage_v, pump_max_voltage_v] when on;
6. the valve/pump sequencer (valve before pump, pump before valve, never both valves open).

Fill = open the fill valve, pump direction +1; drain = open the drain valve, pump -1.

MASS_STEP (``BallastRequest.mass_step_kg``, ``step_id``): the continuous command is idle
(pump off, valves closed: the ballast is held); each new ``step_id`` is carried out once as
ONE timed pulse that the Uno times (vbs_drivers.pulses: sized from the valve and pump
models at the reading's pressures), started when the sequencer has closed and settled and
no earlier pulse is running, through the same interlocks (the direction's interlocks; the
pump pressure limit only for a pump pulse), the mass clipped to the tank's room, the
no-return allowance and the pulse limits (``limited_by`` names the limit). ``take_pulse()``
hands the started pulse to the caller once (``start_pulse``: one sized elsewhere, the
driver's pump proof, under the same conditions); ``status.last_step_id`` /
``last_step_mass_kg`` say what was done (model estimate), ``status.pulse_active`` whether it
still runs (on the ``t_s`` clock). A non-idle command while a pulse runs cancels it (so does
the Uno); an idle one lets it finish. A fill step that the drain path's proof holds back
(``pump_unproven``: past the neutral water with no recent proof) waits, not done, while the
driver runs the proof, and is then carried out whole, in the proof's refill pulse
(``pending_fill_kg`` / ``complete_step``: one pulse, not the refill and then the step;
clipped to what the ceiling left, it was lost: the hold asked again, larger, and overshot).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from vbs_sim.plant import ActuatorCommand
from vbs_sim.pump import pump_model
from vbs_sim.tank import BallastTank
from vbs_sim.valves import HydraulicCircuit

from vbs_drivers.backends.base import Pulse
from vbs_drivers.interlocks import (
    NO_RETURN,
    PUMP_PRESSURE_LIMIT,
    PUMP_UNPROVEN,
    TANK_EMPTY,
    TANK_FULL,
    TankReading,
    blocked_directions,
    first_blocking,
    pump_head_pa,
)
from vbs_drivers.limits import DriverLimits
from vbs_drivers.pulses import VALVE_SETTLE_MS, PulseSizer
from vbs_drivers.sequencer import PumpValveSequencer

__all__ = ["BallastAllocator", "BallastRequest", "TankReading", "Mode", "AllocatorStatus",
           "ActuatorCommand", "Pulse", "PUMP_MAX_FLOW", "PUMP_MIN_FLOW", "REJECTED",
           "SEQUENCING"]

PUMP_MAX_FLOW = "pump_max_flow"    # rate clipped to the 14 V flow at the present head
PUMP_MIN_FLOW = "pump_min_flow"    # rate below the 9 V flow: deadband (off) or 9 V
REJECTED = "rejected_command"      # this request was refused; the previous one is in force
SEQUENCING = "sequencing"          # pump waits for its valve to settle (or to close)


class Mode(enum.IntEnum):
    """vbs_interfaces/BallastCommand MODE_* as plain ints."""

    IDLE = 0
    RATE = 1
    TARGET_MASS = 2
    EMERGENCY_SURFACE = 3
    MASS_STEP = 4


@dataclass(frozen=True)
class BallastRequest:
    mode: int
    rate_kg_s: float = 0.0             # [kg/s] MODE_RATE, + fills
    target_water_mass_kg: float = 0.0  # [kg] MODE_TARGET_MASS
    mass_step_kg: float = 0.0          # [kg] MODE_MASS_STEP: signed mass to move once, + fills
    step_id: int = 0                   # MODE_MASS_STEP: a new id asks for a new step


class FlowModel(Protocol):
    """The flow-vs-voltage curve the allocator inverts (what ``vbs_sim.pump.pump_model``
    returns: the model pump, or the calibrated one)."""

    def flow_m3ps(self, voltage_v: float, dp_pa: float) -> float: ...

    def voltage_for_flow(self, flow_m3ps: float, dp_pa: float) -> float: ...


@dataclass
class AllocatorStatus:
    """What the driver reports on /diagnostics."""

    accepted_count: int = 0
    rejected_count: int = 0
    last_reject_reason: str = ""
    active_interlocks: dict[str, set[int]] = field(default_factory=dict)
    limited_by: str = ""
    wanted_rate_kg_s: float = 0.0      # [kg/s] rate the mode asked for (before limits)
    allocated_rate_kg_s: float = 0.0   # [kg/s] rate the pump command aims at (model)
    last_step_id: int | None = None    # MODE_MASS_STEP step carried out last (None: none yet)
    last_step_mass_kg: float = 0.0     # [kg] what it moved (model estimate), + fills
    step_limited_by: str = ""          # the limit that clipped or refused that step
    pulse_active: bool = False         # a pulse this allocator started still runs
    pulses_started: int = 0            # every timed pulse: a step's, the proof's, its refill
    pulses_cancelled: int = 0          # running pulses a non-idle command cancelled
    pulse_mass_kg: float = 0.0         # [kg] the last pulse's water (model estimate), + fills
    pulse_flow_start_s: float = math.nan   # [s] when its water starts to flow (t_s clock)
    pulse_flow_s: float = 0.0          # [s] how long it flows (the valve's, or the pump's run)


class BallastAllocator:
    """Maps ballast requests to safe actuator commands; keeps the sequencing state."""

    def __init__(self, profile: Any = None, limits: DriverLimits | None = None,
                 pump: FlowModel | None = None, sizer: PulseSizer | None = None):
        if limits is None:
            if profile is None:
                raise ValueError("BallastAllocator needs a profile or explicit limits")
            limits = DriverLimits.from_profile(profile)
        if pump is None:
            if profile is None:
                raise ValueError("BallastAllocator needs a profile or an explicit pump curve")
            pump = pump_model(profile)
        self.limits = limits
        self.pump = pump
        if sizer is None and profile is not None:
            sizer = PulseSizer(HydraulicCircuit(profile.valves, pump),
                               BallastTank.from_params(profile.tank), limits)
        self.sizer = sizer            # None: MODE_MASS_STEP is refused (no model to size it)
        self.sequencer = PumpValveSequencer(limits.valve_settle_s)
        self.status = AllocatorStatus()
        self._request = BallastRequest(Mode.IDLE)
        self._pulse: Pulse | None = None       # started, not yet taken by the caller
        self._pulse_end_s = -math.inf           # [s] when the running pulse ends

    @property
    def request(self) -> BallastRequest:
        """The request in force (the last accepted one)."""
        return self._request

    # -- 1. validation -------------------------------------------------------------------
    def validate(self, request: BallastRequest) -> str:
        """'' if the request is acceptable, else the reason it is refused."""
        lim = self.limits
        try:
            mode = Mode(int(request.mode))
        except (ValueError, TypeError):
            return f"mode {request.mode!r} is not one of {[m.value for m in Mode]}"
        if mode is Mode.RATE:
            r = request.rate_kg_s
            if not math.isfinite(r):
                return f"rate_kg_s is {r!r} (not finite)"
            if abs(r) > lim.max_rate_command_kg_s:
                return (f"rate_kg_s {r:.6g} kg/s is outside "
                        f"+-{lim.max_rate_command_kg_s:.6g} kg/s")
        elif mode is Mode.TARGET_MASS:
            m = request.target_water_mass_kg
            if not math.isfinite(m):
                return f"target_water_mass_kg is {m!r} (not finite)"
            lo, hi = lim.tank_empty_water_mass_kg, lim.tank_full_water_mass_kg
            if not lo <= m <= hi:
                return (f"target_water_mass_kg {m:.6g} kg is outside the tank's "
                        f"[{lo:.6g}, {hi:.6g}] kg")
        elif mode is Mode.MASS_STEP:
            m = request.mass_step_kg
            span = lim.tank_full_water_mass_kg - lim.tank_empty_water_mass_kg
            if self.sizer is None:
                return "mass_step_kg: this allocator has no pulse model (give it a profile)"
            if not math.isfinite(m):
                return f"mass_step_kg is {m!r} (not finite)"
            if abs(m) > span:
                return f"mass_step_kg {m:.6g} kg is outside +-{span:.6g} kg (the tank's range)"
        return ""

    def submit(self, request: BallastRequest) -> str:
        """Validate and, if acceptable, make ``request`` the one in force.

        Returns '' when accepted, else the rejection reason (also counted in ``status``).
        """
        reason = self.validate(request)
        if reason:
            self.status.rejected_count += 1
            self.status.last_reject_reason = reason
            return reason
        self.status.accepted_count += 1
        self._request = BallastRequest(int(request.mode), float(request.rate_kg_s),
                                       float(request.target_water_mass_kg),
                                       float(request.mass_step_kg), int(request.step_id))
        return ""

    def force(self, request: BallastRequest) -> None:
        """Put ``request`` in force without validation counting (the driver's own failsafe
        or hold; never a controller's command)."""
        self._request = request

    # -- 2. mode -> wanted rate ------------------------------------------------------------
    def _max_rate_kg_s(self, direction: int, reading: TankReading) -> float:
        head = pump_head_pa(direction, reading)
        q = self.pump.flow_m3ps(self.limits.pump_max_voltage_v, head)
        return max(0.0, q) * self.limits.water_density_kgpm3

    def wanted_rate_kg_s(self, reading: TankReading) -> float:
        """The signed water mass rate the request in force asks for now [kg/s]."""
        req, lim = self._request, self.limits
        mode = Mode(req.mode)
        if mode is Mode.RATE:
            return req.rate_kg_s
        if mode is Mode.TARGET_MASS:
            error_kg = req.target_water_mass_kg - reading.water_mass_kg
            if not math.isfinite(error_kg) or abs(error_kg) <= lim.target_mass_tolerance_kg:
                return 0.0
            return error_kg / lim.target_mass_time_constant_s
        if mode is Mode.EMERGENCY_SURFACE:  # drain as fast as the pump can
            return -self._max_rate_kg_s(-1, reading) if math.isfinite(
                reading.sea_pressure_pa + reading.tank_air_pressure_pa) else 0.0
        return 0.0

    # -- 3-6. limits, voltage, sequencing -----------------------------------------------------
    def allocate(self, request: BallastRequest, reading: TankReading,
                 t_s: float | None = None) -> tuple[ActuatorCommand, str]:
        """Submit ``request`` and compute the actuator command for ``reading``.

        ``t_s`` [s] is the time of the command on the driver's clock (sim or wall time); it
        drives the valve settle times. Without it the sequence is applied in one call.
        Returns (command, limited_by) where limited_by is '' or the name of the limit that
        changed the command (``rejected_command`` if the request was refused).
        """
        rejected = bool(self.submit(request))
        cmd, limited_by = self.update(reading, t_s)
        if rejected:
            limited_by = REJECTED
            self.status.limited_by = limited_by
        return cmd, limited_by

    def direct(self, direction: int, voltage_v: float, reading: TankReading,
               t_s: float | None = None) -> tuple[ActuatorCommand, str]:
        """A pump command at a given voltage (calibration runs), through the same interlocks,
        voltage range and sequencing as ``update``; a voltage outside the range is refused."""
        lim = self.limits
        if direction not in (-1, 0, 1):
            raise ValueError(f"direction must be -1, 0 or +1, got {direction!r}")
        if direction and not lim.pump_min_voltage_v <= voltage_v <= lim.pump_max_voltage_v:
            raise ValueError(f"voltage_v {voltage_v} V outside [{lim.pump_min_voltage_v}, "
                             f"{lim.pump_max_voltage_v}] V")
        active = blocked_directions(lim, reading)
        self.status.active_interlocks = active
        limited_by = first_blocking(active, direction) if direction else ""
        if limited_by:
            direction = 0
        cmd = self.sequencer.step(direction, voltage_v if direction else 0.0, t_s)
        if direction and cmd.pump_direction == 0:
            limited_by = SEQUENCING
        self.status.limited_by = limited_by
        return cmd, limited_by

    def update(self, reading: TankReading, t_s: float | None = None
               ) -> tuple[ActuatorCommand, str]:
        """Recompute the command for the request in force (e.g. on a new telemetry frame)."""
        lim = self.limits
        active = blocked_directions(lim, reading)
        self.status.active_interlocks = active
        rate = self.wanted_rate_kg_s(reading)
        self.status.wanted_rate_kg_s = rate
        direction = (rate > 0.0) - (rate < 0.0)
        limited_by = ""
        voltage = 0.0
        if direction != 0:
            limited_by = first_blocking(active, direction)
            if limited_by:
                direction = 0
        allocated = 0.0
        if direction != 0:
            head = pump_head_pa(direction, reading)
            rho = lim.water_density_kgpm3
            q_want = abs(rate) / rho                                  # [m^3/s]
            q_min = max(0.0, self.pump.flow_m3ps(lim.pump_min_voltage_v, head))
            q_max = max(0.0, self.pump.flow_m3ps(lim.pump_max_voltage_v, head))
            if q_max <= 0.0:  # the pump cannot move water against this head at all
                direction, limited_by = 0, PUMP_MAX_FLOW
            elif q_want >= q_max:
                voltage = lim.pump_max_voltage_v
                allocated = q_max
                limited_by = PUMP_MAX_FLOW if q_want > q_max else ""
            elif q_want <= q_min:
                limited_by = PUMP_MIN_FLOW
                # TARGET_MASS runs at 9 V until within tolerance (a deadband would stall it
                # short of the target); RATE applies the deadband
                tracking = Mode(self._request.mode) is Mode.TARGET_MASS
                if tracking or q_want >= lim.min_flow_deadband_fraction * q_min:
                    voltage, allocated = lim.pump_min_voltage_v, q_min
                else:
                    direction = 0
            else:
                voltage = self.pump.voltage_for_flow(q_want, head)
                voltage = min(max(voltage, lim.pump_min_voltage_v), lim.pump_max_voltage_v)
                allocated = q_want
            allocated *= direction * rho
        cmd = self.sequencer.step(direction, voltage, t_s)
        if direction != 0 and cmd.pump_direction == 0 and not limited_by:
            limited_by = SEQUENCING
        self.status.allocated_rate_kg_s = allocated if cmd.pump_direction != 0 else 0.0
        if cmd.pump_direction or cmd.fill_valve_open or cmd.drain_valve_open:
            if t_s is not None and t_s < self._pulse_end_s:
                self.status.pulses_cancelled += 1
            self._pulse_end_s = -math.inf       # a non-idle command cancels a running pulse
        if Mode(self._request.mode) is Mode.MASS_STEP:
            limited_by = self._mass_step(reading, active, t_s)
        self.status.pulse_active = t_s is not None and t_s < self._pulse_end_s
        self.status.limited_by = limited_by
        return cmd, limited_by

    # -- MODE_MASS_STEP ------------------------------------------------------------------------
    def take_pulse(self) -> Pulse | None:
        """The pulse the last ``update``/``allocate`` started (once), else None."""
        pulse, self._pulse = self._pulse, None
        return pulse

    @property
    def pulses_cancelled(self) -> int:
        return self.status.pulses_cancelled

    def _ready_for_pulse(self, t_s: float | None) -> bool:
        """Valves closed and settled, and no earlier pulse running."""
        return self.sequencer.closed_and_settled(t_s) and not (
            t_s is not None and t_s < self._pulse_end_s)

    def _start(self, pulse: Pulse, t_s: float | None, mass_kg: float) -> None:
        """Start ``pulse``, which moves ``mass_kg`` (model estimate, + fills): reported in
        the status (ActuatorState.pulses_started, pulse_mass_kg, pulse_flow_*) so that the
        controller's estimate takes a pulse's water as it flows, whoever started it."""
        self._pulse = pulse
        st = self.status
        st.pulses_started += 1
        pump = pulse.voltage_v > 0.0
        st.pulse_mass_kg, st.pulse_flow_s = float(mass_kg), pulse.duration_ms / 1000.0
        st.pulse_flow_start_s = math.nan if t_s is None else \
            t_s + (VALVE_SETTLE_MS / 1000.0 if pump else 0.0)   # the pump after its valve
        if t_s is not None:
            self._pulse_end_s = t_s + (pulse.duration_ms + (2 * VALVE_SETTLE_MS if pump
                                                            else 0) + 1) / 1000.0
            st.pulse_active = True

    def start_pulse(self, pulse: Pulse, t_s: float | None, mass_kg: float) -> bool:
        """Start a pulse sized elsewhere (the driver's pump proof: ``mass_kg`` its model
        water, + fills) once the hydraulics are ready, as a step's would be; False: not yet
        (call again on the next frame)."""
        if not self._ready_for_pulse(t_s):
            return False
        self._start(pulse, t_s, mass_kg)
        return True

    def pending_fill_kg(self, request: BallastRequest | None) -> float:
        """[kg] the fill of ``request`` when it is a mass step the drain path's proof holds
        back (``pump_unproven``, not yet done), else 0: the proof's refill pulse carries it
        (vbs_drivers.pump_proof: one pulse instead of two, two valve edges fewer)."""
        st = self.status
        if (request is None or Mode(request.mode) is not Mode.MASS_STEP
                or request.step_id == st.last_step_id or request.mass_step_kg <= 0.0
                or st.step_limited_by != PUMP_UNPROVEN):
            return 0.0
        return request.mass_step_kg

    def complete_step(self, request: BallastRequest, moved_kg: float,
                      limited_by: str = "") -> None:
        """Report ``request``'s mass step done by a pulse started elsewhere (``start_pulse``)."""
        st = self.status
        st.last_step_id, st.last_step_mass_kg = request.step_id, moved_kg
        st.step_limited_by = limited_by

    def _mass_step(self, reading: TankReading, active: dict[str, set[int]],
                   t_s: float | None) -> str:
        """Start the request's step if it is new and the hydraulics are ready; returns the
        step's limited_by (kept while it is the last step)."""
        req, st = self._request, self.status
        if req.step_id == st.last_step_id:
            return st.step_limited_by
        if not self._ready_for_pulse(t_s):
            return SEQUENCING                       # waits for the valves / the last pulse
        mass, limited_by = self._clip_step(req.mass_step_kg, reading, active)
        if limited_by == PUMP_UNPROVEN:
            st.step_limited_by = limited_by        # pending: the driver proves the drain
            return limited_by                      # path first (module doc)
        plan = self.sizer.size(mass, reading) if mass else None
        if plan is not None and plan.pulse is not None and plan.pulse.voltage_v > 0.0:
            blocked = first_blocking({PUMP_PRESSURE_LIMIT: active.get(PUMP_PRESSURE_LIMIT,
                                                                      set())},
                                     plan.pulse.direction)
            if blocked:
                plan, limited_by = None, blocked
        moved = 0.0
        if plan is not None:
            limited_by = limited_by or plan.limited_by
            if plan.pulse is not None:
                self._start(plan.pulse, t_s, plan.mass_kg)
                moved = plan.mass_kg
        st.last_step_id, st.last_step_mass_kg = req.step_id, moved
        st.step_limited_by = limited_by
        return limited_by

    def _clip_step(self, mass_kg: float, reading: TankReading,
                   active: dict[str, set[int]]) -> tuple[float, str]:
        """The step's mass after the direction's interlocks and the room the tank (and the
        no-return allowance) leaves: (mass, limited_by)."""
        if mass_kg == 0.0:
            return 0.0, ""
        d = 1 if mass_kg > 0.0 else -1
        # a timed step is clipped to the proof's room exactly below (no frame's fill runs
        # on past it, interlocks.PROOF_FRAME_FILL_KG): it blocks only once there is none
        others = {k: v for k, v in active.items() if k != PUMP_PRESSURE_LIMIT and not (
            k == PUMP_UNPROVEN and reading.proof_allowance_kg > 0.0)}
        blocked = first_blocking(others, d)
        if blocked:
            return 0.0, blocked
        lim = self.limits
        if d > 0:
            room = {TANK_FULL: lim.tank_full_water_mass_kg - reading.water_mass_kg,
                    NO_RETURN: reading.fill_allowance_kg,
                    PUMP_UNPROVEN: reading.proof_allowance_kg}
        else:
            room = {TANK_EMPTY: reading.water_mass_kg - lim.tank_empty_water_mass_kg}
        name, left = min(room.items(), key=lambda kv: kv[1])
        if abs(mass_kg) > left:
            return d * max(left, 0.0), name
        return mass_kg, ""
