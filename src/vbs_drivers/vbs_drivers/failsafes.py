"""The driver's sensor and actuator failsafes (issue 10): named conditions judged on every
telemetry frame (and, for stale depth, on the wall clock), latched until the condition is
gone AND an operator clears them (the driver's ``clear_failsafe`` service). No ROS in here.

Each condition, its rule and why it cannot fire on a vehicle resting at the surface or
holding at depth (../../shared/notes/safety.md: a pressure reading at rest is steady):

- ``depth_stale``: no in-range depth reading for ``depth_stale_s`` of wall time after one
  had come (telemetry stopped, or only unusable frames). Judged on the wall clock because a
  dead telemetry stream stops the telemetry clock too. A resting vehicle still reports.
- ``depth_out_of_range``: the reading outside what the transducer can give (shallower than
  ``-out_of_range_margin_m``, i.e. below its zero output; deeper than the profile's
  ``sensor_max_depth_m`` + the margin; the ADC saturated; no samples) for
  ``out_of_range_s`` of telemetry time. One bad frame (the sim Uno's 0-count first frame
  before protocol 2) is not published and not a failsafe; it persisting is. At the surface
  the reading is the transducer's zero, inside the range.
- ``depth_frozen``: the reading bit-identical frame after frame while the flow count says
  water moved under a commanded movement (pump on, a valve open, a pulse) by a net
  ``frozen_water_kg`` in one direction, for at least ``frozen_min_s``, away from the
  surface (frozen value deeper than ``surface_depth_m``). Never against time alone: a
  vehicle holding with the valves closed moves no water, and at the surface a hull pinned
  by its buoyancy does not move whatever the pump does.
- ``depth_jump``: a change between frames larger than ``jump_max_speed_mps`` x dt (the
  fastest heave the dynamics allow, with margin: terminal velocity at the full ballast
  range is ~0.8 m/s) plus ``jump_noise_m`` plus 6 sigma of the two readings, happening
  ``jump_count`` times within ``jump_window_s``: a single offset step (one event) or a
  single spike (two) is not a failsafe; a glitching sensor is.
- ``pump_no_flow``: the Uno reports the pump on, the pump model expects at least
  ``no_flow_min_lpm`` at the applied voltage against the present head, and not one flow
  pulse for ``no_flow_s`` of telemetry time. A pump that is off, or that runs against a
  head it cannot overcome, is not judged, nor a drain while the tank may be empty (the
  water estimate within 3 sigma + one pulse of the empty limit). Also (``FrameFacts.drain_dead``) while the drain
  path's proof (vbs_drivers.pump_proof) judges the drain path dead: timed drain pulses
  (its proof pulses, the hold's drain steps) that moved no water, twice in a row; present
  until a pump drain moves water again. A pulse expected to move less than a few flow
  pulses, or one with the open drain valve alone moving water (near the surface), is not
  judged; neither is a drain of an empty tank.

The action of every one (the driver core applies it): ascend (emergency drain through the
allocator's interlocks). With a dead drain path that drain moves nothing, but it never
fills: the vehicle stays as heavy as it was (near neutral when the proof refused the fill
that would have made it heavy), and it rises if the pump comes back. ``stale_commands`` (the controller fell silent) lives in the core:
it clears by itself when commands come back.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from vbs_sim.parameters import check_fields, param
from vbs_uno.board import pump_voltage_for_pwm

from vbs_drivers.interlocks import TankReading, pump_head_pa
from vbs_drivers.telemetry import FlowIntegrator, PressureEstimate, RawTelemetry

STALE_COMMANDS = "stale_commands"
DEPTH_STALE = "depth_stale"
DEPTH_OUT_OF_RANGE = "depth_out_of_range"
DEPTH_FROZEN = "depth_frozen"
DEPTH_JUMP = "depth_jump"
PUMP_NO_FLOW = "pump_no_flow"
EMERGENCY_FROM_OTHER = "emergency_surface"   # MODE_EMERGENCY_SURFACE from a non-owner
M3PS_TO_LPM = 60_000.0
LATCHING = (DEPTH_STALE, DEPTH_OUT_OF_RANGE, DEPTH_FROZEN, DEPTH_JUMP, PUMP_NO_FLOW,
            EMERGENCY_FROM_OTHER)


@dataclass(frozen=True, kw_only=True)
class FailsafeConfig:
    """The detectors' thresholds (the driver node's ``failsafe.*`` parameters)."""

    depth_stale_s: float = param(2.0, "s, wall", 0.1, 600.0,
                                 doc="no in-range depth reading for this long: depth_stale")
    out_of_range_margin_m: float = param(1.0, "m", 0.0, 100.0,
                                         doc="reading this far outside the transducer's "
                                             "range (above its zero, below its maximum)")
    out_of_range_s: float = param(0.5, "s", 0.0, 60.0,
                                  doc="out of range this long (telemetry time): "
                                      "depth_out_of_range")
    frozen_water_kg: float = param(0.2, "kg", 0.001, 10.0,
                                   doc="net water moved while the reading stayed "
                                       "bit-identical: depth_frozen")
    frozen_min_s: float = param(2.0, "s", 0.0, 600.0,
                                doc="and for at least this long (telemetry time)")
    surface_depth_m: float = param(1.0, "m", 0.0, 50.0,
                                   doc="frozen is not judged at readings shallower than this")
    jump_max_speed_mps: float = param(2.0, "m/s", 0.1, 100.0,
                                      doc="fastest heave the dynamics allow (with margin)")
    jump_noise_m: float = param(0.5, "m", 0.0, 100.0,
                                doc="reading noise allowed on top of that per frame")
    jump_count: int = param(3, "-", 1, 1000, doc="jumps within jump_window_s: depth_jump")
    jump_window_s: float = param(10.0, "s", 0.1, 3600.0, doc="window of jump_count")
    no_flow_s: float = param(3.0, "s", 0.1, 600.0,
                             doc="pump on, flow expected, no flow pulse this long: "
                                 "pump_no_flow")
    no_flow_min_lpm: float = param(0.5, "L/min", 0.0, 100.0,
                                   doc="pump_no_flow is judged only when the model expects "
                                       "at least this flow")

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class FrameFacts:
    """What one telemetry frame says, as the detectors need it (SI)."""

    t_s: float                  # [s] telemetry stamp
    adc: float                  # [counts] the reading as received (bit-identity)
    in_range: bool              # the reading is one the transducer can give
    depth_m: float              # [m] converted reading (nan when not in range)
    depth_std_m: float          # [m] its 1-sigma
    water_moved_kg: float       # [kg] signed water the flow count says moved this frame
    movement_commanded: bool    # pump on, a valve open or a pulse running in the frame
    pump_on: bool               # the Uno reports the pump running
    pump_expected_lpm: float    # [L/min] model flow at the applied voltage and head
    flow_pulses: int            # pulses counted in this frame
    drain_dead: str = ""        # the drain path's proof: why the path is dead ('' = not)


def frame_facts(frame: RawTelemetry, pressure: PressureEstimate, valid: bool,
                reading: TankReading, pump, flow: FlowIntegrator, driver_moving: bool,
                drain_dead: str = "") -> FrameFacts:
    """The facts of a frame: the reading, what the flow count moved, what the Uno reports
    its actuators did (``driver_moving``: the driver had a valve open or a pulse running),
    the pump model's flow at the PWM's voltage against the head of ``reading``, the drain
    proof's verdict (``drain_dead``)."""
    pump_on = frame.pump_direction != 0 and frame.pump_pwm > 0
    expected = 0.0
    # a drain from a tank that may be empty (the estimate within 3 sigma + a pulse of the
    # empty limit) is expected to move nothing
    empty = flow.model.tank_empty_water_mass_kg + 3.0 * flow.water_std_kg + \
        flow.model.pulse_mass_kg
    maybe_empty = frame.pump_direction < 0 and reading.water_mass_kg <= empty
    if pump_on and not maybe_empty and math.isfinite(reading.sea_pressure_pa
                                                     + reading.tank_air_pressure_pa):
        q = pump.flow_m3ps(pump_voltage_for_pwm(frame.pump_pwm),
                           pump_head_pa(frame.pump_direction, reading))
        expected = max(0.0, q) * M3PS_TO_LPM
    moving = (pump_on or frame.fill_valve_open or frame.drain_valve_open
              or frame.pulse_state != 0 or driver_moving)
    return FrameFacts(frame.stamp_s, frame.pressure_adc, valid,
                      pressure.depth_m if valid else math.nan,
                      math.sqrt(pressure.depth_variance_m2), flow.last_moved_kg, moving,
                      pump_on, expected, flow.last_pulses, drain_dead)


@dataclass
class Latch:
    since_s: float              # telemetry (or wall) time it fired [s]
    detail: str
    count: int = 1              # times it fired while latched


@dataclass
class _Frozen:
    adc: float = math.nan
    since_s: float = math.nan
    depth_m: float = math.nan
    net_kg: float = 0.0


@dataclass
class _State:
    last_valid_wall_s: float | None = None
    out_of_range_since_s: float | None = None
    frozen: _Frozen = field(default_factory=_Frozen)
    last_depth: tuple[float, float, float] | None = None   # (t, depth, std)
    jumps: deque = field(default_factory=deque)
    no_flow_since_s: float | None = None


class FailsafeMonitor:
    """Detectors + latches. ``on_frame`` / ``on_wall_clock`` return the reasons that fired
    now; ``latched`` lists what holds; ``clear()`` releases latches whose condition is gone."""

    def __init__(self, config: FailsafeConfig | None = None):
        self.cfg = config or FailsafeConfig()
        self.active: set[str] = set()             # conditions present now
        self.latched: dict[str, Latch] = {}
        self.fired_count: dict[str, int] = {}
        self.unusable_frames = 0                   # frames whose reading was not published
        self._s = _State()

    @property
    def reasons(self) -> list[str]:
        return list(self.latched)

    def _fire(self, reason: str, t_s: float, detail: str) -> bool:
        self.active.add(reason)
        if reason in self.latched:
            return False
        self.latched[reason] = Latch(t_s, detail)
        self.fired_count[reason] = self.fired_count.get(reason, 0) + 1
        return True

    def latch(self, reason: str, t_s: float, detail: str) -> bool:
        """Latch an event judged elsewhere (an emergency surface from a non-owner): held
        until cleared, its condition counts as gone at once."""
        if reason in self.latched:
            self.latched[reason].count += 1
            return False
        self.latched[reason] = Latch(t_s, detail)
        self.fired_count[reason] = self.fired_count.get(reason, 0) + 1
        return True

    def clear(self) -> tuple[list[str], list[str]]:
        """Release the latches whose condition is gone: (cleared, still held)."""
        cleared = [r for r in self.latched if r not in self.active]
        for r in cleared:
            del self.latched[r]
        return cleared, list(self.latched)

    # -- wall clock --------------------------------------------------------------------------
    def on_wall_clock(self, wall_s: float) -> list[str]:
        last = self._s.last_valid_wall_s
        if last is not None and wall_s - last > self.cfg.depth_stale_s:
            return [DEPTH_STALE] if self._fire(
                DEPTH_STALE, wall_s, f"no in-range depth for {wall_s - last:.1f} s") else []
        return []

    # -- per frame ---------------------------------------------------------------------------
    def on_frame(self, f: FrameFacts, wall_s: float) -> list[str]:
        fired: list[str] = []
        if f.in_range:
            self._s.last_valid_wall_s = wall_s
            self.active.discard(DEPTH_STALE)
        else:
            self.unusable_frames += 1
        for reason, detail in (self._out_of_range(f), self._frozen(f), self._jump(f),
                               self._no_flow(f)):
            if detail and self._fire(reason, f.t_s, detail):
                fired.append(reason)
            elif not detail:
                self.active.discard(reason)
        return fired

    def _out_of_range(self, f: FrameFacts) -> tuple[str, str]:
        s = self._s
        if f.in_range:
            s.out_of_range_since_s = None
            return DEPTH_OUT_OF_RANGE, ""
        if s.out_of_range_since_s is None:
            s.out_of_range_since_s = f.t_s
        held = f.t_s - s.out_of_range_since_s
        if held >= self.cfg.out_of_range_s:
            return DEPTH_OUT_OF_RANGE, f"reading {f.adc:.2f} counts out of range for " \
                                       f"{held:.1f} s"
        return DEPTH_OUT_OF_RANGE, ""

    def _frozen(self, f: FrameFacts) -> tuple[str, str]:
        z, cfg = self._s.frozen, self.cfg
        if not f.in_range or f.adc != z.adc:
            self._s.frozen = _Frozen(f.adc, f.t_s, f.depth_m)
            return DEPTH_FROZEN, ""
        if f.movement_commanded:
            z.net_kg += f.water_moved_kg
        if (abs(z.net_kg) >= cfg.frozen_water_kg and f.t_s - z.since_s >= cfg.frozen_min_s
                and z.depth_m > cfg.surface_depth_m):
            return DEPTH_FROZEN, (f"reading {f.adc:.4f} counts unchanged for "
                                  f"{f.t_s - z.since_s:.1f} s while {z.net_kg:+.3f} kg "
                                  "of water moved")
        return DEPTH_FROZEN, ""

    def _jump(self, f: FrameFacts) -> tuple[str, str]:
        s, cfg = self._s, self.cfg
        if not f.in_range:
            return DEPTH_JUMP, self._jump_detail(f.t_s)
        last, s.last_depth = s.last_depth, (f.t_s, f.depth_m, f.depth_std_m)
        if last is not None:
            dt = f.t_s - last[0]
            if 0.0 < dt:
                allowed = (cfg.jump_max_speed_mps * dt + cfg.jump_noise_m
                           + 6.0 * math.hypot(last[2], f.depth_std_m))
                if abs(f.depth_m - last[1]) > allowed:
                    s.jumps.append(f.t_s)
        return DEPTH_JUMP, self._jump_detail(f.t_s)

    def _jump_detail(self, t_s: float) -> str:
        jumps, cfg = self._s.jumps, self.cfg
        while jumps and t_s - jumps[0] > cfg.jump_window_s:
            jumps.popleft()
        if len(jumps) >= cfg.jump_count:
            return f"{len(jumps)} depth jumps within {cfg.jump_window_s:g} s"
        return ""

    def _no_flow(self, f: FrameFacts) -> tuple[str, str]:
        s, cfg = self._s, self.cfg
        if f.drain_dead:
            return PUMP_NO_FLOW, f.drain_dead
        judged = f.pump_on and f.pump_expected_lpm >= cfg.no_flow_min_lpm
        if not judged or f.flow_pulses > 0:
            s.no_flow_since_s = None
            return PUMP_NO_FLOW, ""
        if s.no_flow_since_s is None:
            s.no_flow_since_s = f.t_s
        held = f.t_s - s.no_flow_since_s
        if held >= cfg.no_flow_s:
            return PUMP_NO_FLOW, (f"pump on, {f.pump_expected_lpm:.2f} L/min expected, no "
                                  f"flow pulse for {held:.1f} s")
        return PUMP_NO_FLOW, ""
