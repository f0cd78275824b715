"""The driver's drop-weight release policy: when ballast can no longer bring the vehicle up.

A release ends the mission (the weight is gone for good), so it is decided on evidence that
the water ballast has lost, never on a vehicle that could still come back by pumping. The
driver releases (once; latched, `reason` says why) when, with a valid depth reading at or
below ``dead_drain_depth_m`` (below a few metres only the pump puts water out: the tank air
is under the sea pressure) or, between ``min_depth_m`` and there, the vehicle sinking faster
than ``sinking_speed_mps`` (never at the surface: a hull bobbing there has a velocity), and for the first two not rising faster than ``rising_speed_mps`` (a
vehicle on its way up comes back by itself; if it stops rising, the rule fires then):

- ``dead_drain``: a dead drain path is latched (``DEAD_DRAIN_FAILSAFES``: ``pump_no_flow``,
  the pump on with no flow pulse, which is also what a drain valve stuck closed gives);
- ``tank_flooding``: water comes in while the driver and the Uno have the pump off, both
  valves closed and no pulse running (flow pulses over ``flooding_s`` of such frames), at a
  rate above what the pump could drain at full voltage against the present head: a valve
  stuck open floods the tank faster than the pump drains it;
- ``no_return``: the no-return margin (`vbs_drivers.recovery`) has been at or below
  ``no_return_margin_m`` while sinking faster than ``sinking_speed_mps`` for ``no_return_s``
  (its velocity window: a reading that jumps makes a velocity of a few frames), with no
  depth failsafe latched (``DEPTH_FAILSAFES``: a depth the driver distrusts is no
  evidence): no drain started now could stop the descent.

Also latched: ``operator`` (the driver's ``release_drop_weight`` service) and
``uno_<reason>`` when the Uno reports that it released by itself (protocol 3
`vbs_uno.protocol.DropWeight`). No ROS in here; `DriverCore` feeds it every frame and puts
``release_drop_weight`` on every command once released (the Uno latches it too).
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Collection
from dataclasses import dataclass, replace

from vbs_sim.parameters import check_fields, from_flat, param
from vbs_sim.plant import ActuatorCommand
from vbs_uno.protocol import DropWeight

from vbs_drivers.failsafes import (
    DEPTH_FROZEN,
    DEPTH_JUMP,
    DEPTH_OUT_OF_RANGE,
    DEPTH_STALE,
    PUMP_NO_FLOW,
    FrameFacts,
)
from vbs_drivers.interlocks import TankReading, pump_head_pa
from vbs_drivers.limits import DriverLimits
from vbs_drivers.recovery import RecoveryState
from vbs_drivers.telemetry import RawTelemetry

DEAD_DRAIN = "dead_drain"
TANK_FLOODING = "tank_flooding"
NO_RETURN = "no_return"
OPERATOR = "operator"
UNO_PREFIX = "uno_"
DEAD_DRAIN_FAILSAFES = (PUMP_NO_FLOW,)   # latched failsafes that prove the drain path dead
DEPTH_FAILSAFES = (DEPTH_STALE, DEPTH_OUT_OF_RANGE, DEPTH_FROZEN, DEPTH_JUMP)


@dataclass(frozen=True, kw_only=True)
class DropWeightConfig:
    """The policy's thresholds (the driver node's ``drop_weight.*`` parameters)."""

    dead_drain_depth_m: float = param(
        3.0, "m", 0.0, 1000.0,
        doc="a dead drain path (or flooding, no return) at or below this depth releases")
    min_depth_m: float = param(
        1.0, "m", 0.0, 1000.0, doc="never released shallower than this (the vehicle is back)")
    sinking_speed_mps: float = param(
        0.05, "m/s", 0.0, 10.0,
        doc="... or, shallower, sinking faster than this; no_return needs it at any depth")
    rising_speed_mps: float = param(
        0.1, "m/s", 0.0, 10.0,
        doc="dead_drain and tank_flooding wait while the vehicle rises faster than this")
    flooding_s: float = param(
        1.0, "s", 0.1, 60.0,
        doc="closed-path frames over which uncommanded inflow is measured: tank_flooding")
    no_return_margin_m: float = param(
        0.0, "m", -1000.0, 1000.0,
        doc="release when the no-return margin is at or below this while sinking ...")
    no_return_s: float = param(2.0, "s", 0.0, 60.0, doc="... for this long")

    def __post_init__(self) -> None:
        check_fields(self)


class DropWeightPolicy:
    def __init__(self, config: DropWeightConfig, limits: DriverLimits):
        self.cfg = config
        self.limits = limits
        self.reason = ""                  # "" while attached
        self.released_t_s = math.nan
        self.detail = ""
        self._closed_s = 0.0              # closed-path time and pulses in the window
        self._closed_kg = 0.0
        self._last_closed_t: float | None = None
        self.flooding_kgps = 0.0          # last window's inflow and the pump's drain rate
        self.pump_drain_kgps = math.nan
        self._no_return_since: float | None = None

    @classmethod
    def from_params(cls, params: dict, limits: DriverLimits) -> DropWeightPolicy:
        """From the driver node's flat ``drop_weight.*`` parameters."""
        return cls(from_flat(DropWeightConfig, params, "drop_weight."), limits)

    @property
    def released(self) -> bool:
        return bool(self.reason)

    def apply(self, command: ActuatorCommand) -> ActuatorCommand:
        """The command as sent: once released, every command carries the release."""
        return replace(command, release_drop_weight=True) if self.released else command

    def latch(self, reason: str, t_s: float, detail: str) -> bool:
        """Release for `reason` (True the first time; the first reason stays)."""
        if self.released:
            return False
        self.reason, self.released_t_s, self.detail = reason, t_s, detail
        return True

    def operator_release(self, frame: RawTelemetry | None, events: list | deque
                         ) -> tuple[bool, str]:
        """The operator's release (the Trigger service's answer); the event logged."""
        new = self.latch(OPERATOR, frame.stamp_s if frame is not None else math.nan,
                         "released by the operator")
        message = "released" if new else f"already released ({self.reason})"
        events.append(f"drop weight: {message} (operator)")
        return True, message

    def _pump_drain_kgps(self, pump, reading: TankReading) -> float:
        if not math.isfinite(reading.sea_pressure_pa + reading.tank_air_pressure_pa):
            return math.nan
        q = pump.flow_m3ps(self.limits.pump_max_voltage_v, pump_head_pa(-1, reading))
        return max(0.0, q) * self.limits.water_density_kgpm3

    def _flooding(self, facts: FrameFacts, closed: bool, pump, reading: TankReading,
                  pulse_mass_kg: float) -> str:
        """'' or the detail of a tank_flooding: inflow over closed frames above the pump."""
        last, self._last_closed_t = self._last_closed_t, (facts.t_s if closed else None)
        if not closed or last is None or facts.t_s <= last:
            return ""
        self._closed_s += facts.t_s - last
        self._closed_kg += facts.flow_pulses * pulse_mass_kg
        if self._closed_s < self.cfg.flooding_s:
            return ""
        self.flooding_kgps = self._closed_kg / self._closed_s
        self.pump_drain_kgps = self._pump_drain_kgps(pump, reading)
        self._closed_s = self._closed_kg = 0.0
        if self.flooding_kgps > self.pump_drain_kgps:    # nan (no head known): never
            return (f"{self.flooding_kgps * 1000:.0f} g/s in with pump and valves closed, "
                    f"the pump drains {self.pump_drain_kgps * 1000:.0f} g/s here")
        return ""

    def on_frame(self, facts: FrameFacts, frame: RawTelemetry, reading: TankReading,
                 recovery: RecoveryState, latched: Collection[str], pump,
                 pulse_mass_kg: float, events: list | deque | None = None) -> str:
        """One telemetry frame; the reason when this frame releases (and the event appended
        to ``events``), else ''."""
        why = self._judge(facts, frame, reading, recovery, latched, pump, pulse_mass_kg)
        if why and events is not None:
            events.append(f"drop weight released ({why}): {self.detail}")
        return why

    def _judge(self, facts: FrameFacts, frame: RawTelemetry, reading: TankReading,
               recovery: RecoveryState, latched: Collection[str], pump,
               pulse_mass_kg: float) -> str:
        if frame.drop_weight_state and not self.released:
            name = DropWeight(frame.drop_weight_state).name.lower()
            self.latch(UNO_PREFIX + name, facts.t_s, "the Uno reports the drop weight released")
            return self.reason
        closed = not facts.movement_commanded and frame.autonomy_state == 0
        flooding = self._flooding(facts, closed, pump, reading, pulse_mass_kg)
        if self.released or not math.isfinite(facts.depth_m):
            self._no_return_since = None
            return ""
        cfg = self.cfg
        sinking = recovery.velocity_mps > cfg.sinking_speed_mps
        no_return = self._no_return(facts.t_s, sinking
                                    and recovery.margin_m <= cfg.no_return_margin_m
                                    and not any(r in latched for r in DEPTH_FAILSAFES))
        if facts.depth_m < cfg.min_depth_m or not (facts.depth_m >= cfg.dead_drain_depth_m
                                                    or sinking):
            return ""
        where = f"at {facts.depth_m:.1f} m, heave {recovery.velocity_mps:+.2f} m/s"
        dead = [r for r in DEAD_DRAIN_FAILSAFES if r in latched]
        rising = recovery.velocity_mps < -cfg.rising_speed_mps
        if dead and not rising:
            self.latch(DEAD_DRAIN, facts.t_s, f"{', '.join(dead)} {where}")
        elif flooding and not rising:
            self.latch(TANK_FLOODING, facts.t_s, f"{flooding} {where}")
        elif no_return:
            self.latch(NO_RETURN, facts.t_s, f"no-return margin {recovery.margin_m:.1f} m "
                       f"for {cfg.no_return_s:g} s {where}")
        return self.reason

    def _no_return(self, t_s: float, condition: bool) -> bool:
        """The no-return condition has held for no_return_s."""
        if not condition:
            self._no_return_since = None
            return False
        if self._no_return_since is None or t_s < self._no_return_since:
            self._no_return_since = t_s
        return t_s - self._no_return_since >= self.cfg.no_return_s
