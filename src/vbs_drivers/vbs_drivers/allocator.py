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
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from vbs_sim.plant import ActuatorCommand
from vbs_sim.pump import pump_model

from vbs_drivers.interlocks import (
    TankReading,
    blocked_directions,
    first_blocking,
    pump_head_pa,
)
from vbs_drivers.limits import DriverLimits
from vbs_drivers.sequencer import PumpValveSequencer

__all__ = ["BallastAllocator", "BallastRequest", "TankReading", "Mode", "AllocatorStatus",
           "ActuatorCommand", "PUMP_MAX_FLOW", "PUMP_MIN_FLOW", "REJECTED", "SEQUENCING"]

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


@dataclass(frozen=True)
class BallastRequest:
    mode: int
    rate_kg_s: float = 0.0             # [kg/s] MODE_RATE, + fills
    target_water_mass_kg: float = 0.0  # [kg] MODE_TARGET_MASS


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


class BallastAllocator:
    """Maps ballast requests to safe actuator commands; keeps the sequencing state."""

    def __init__(self, profile: Any = None, limits: DriverLimits | None = None,
                 pump: FlowModel | None = None):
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
        self.sequencer = PumpValveSequencer(limits.valve_settle_s)
        self.status = AllocatorStatus()
        self._request = BallastRequest(Mode.IDLE)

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
                                       float(request.target_water_mass_kg))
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
        self.status.limited_by = limited_by
        return cmd, limited_by
