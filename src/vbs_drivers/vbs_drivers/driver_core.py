"""The driver's logic without ROS: ballast commands and telemetry in, actuator commands,
engineering-unit estimates and diagnostics out (the node only adapts messages). Stamps:
integer ns on the node's clock (README, "Stamps and lockstep").

Which request is in force (``_forced``), most important first:
1. a calibration procedure runs: its commands;
2. not armed (lifecycle not active): hold (pump off, valves closed) - nothing actuates;
3. a latched failsafe (vbs_drivers.failsafes: sensor/actuator faults, an emergency surface
   from a non-owner): ascend, an emergency drain through the allocator's interlocks, until
   the condition is gone and ``clear_failsafe`` is called; a released drop weight
   (vbs_drivers.drop_weight_policy) the same, for good;
4. no ballast command yet: hold, unless the Uno was draining by itself (link loss or its
   depth guard) when the driver started: then the drain goes on (a respawned driver must
   not stop the Uno's rescue of a heavy vehicle before a controller commands);
5. ballast commands stale (telemetry stamp - last valid ballast stamp > command_timeout_s):
   ``stale_commands``, the ``failsafe_action`` (drain or hold), ownership released; clears
   when commands come back;  6. the drain path's proof (vbs_drivers.pump_proof) wanted or
   running: hold (``pump_proof``);  7. the owner's last accepted request.
Whose commands count: vbs_drivers.authority; fill allowances: vbs_drivers.recovery, the proof.
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from vbs_sim.calibration import Calibration
from vbs_sim.parameters import from_flat
from vbs_sim.plant import IDLE, ActuatorCommand
from vbs_sim.profile import VehicleProfile
from vbs_sim.pump import pump_model
from vbs_sim.tank import BallastTank
from vbs_sim.valves import HydraulicCircuit

from vbs_drivers.actuator_level import BallastScale
from vbs_drivers.allocator import REJECTED, BallastAllocator, BallastRequest, Mode
from vbs_drivers.authority import CommandAuthority
from vbs_drivers.backends.base import LinkHealth, Pulse
from vbs_drivers.driver_calibration import CalibrationRunner
from vbs_drivers.driver_diagnostics import DiagStatus, driver_diagnostics
from vbs_drivers.driver_outputs import ActuatorEstimate, StampedCommand, TelemetryOutput
from vbs_drivers.drop_weight_policy import DropWeightPolicy
from vbs_drivers.failsafes import (
    EMERGENCY_FROM_OTHER,
    STALE_COMMANDS,
    FailsafeConfig,
    FailsafeMonitor,
    frame_facts,
)
from vbs_drivers.interlocks import PUMP_UNPROVEN, TankReading, pump_head_pa
from vbs_drivers.limits import DriverLimits, default_tuning
from vbs_drivers.pulses import PulseSizer
from vbs_drivers.pump_proof import PUMP_PROOF, DrainProof, PumpProofConfig
from vbs_drivers.recovery import NoReturnConfig, NoReturnGuard
from vbs_drivers.telemetry import (
    FlowIntegrator,
    PressureEstimate,
    RawTelemetry,
    TankEstimate,
    TelemetryConverter,
    sensor_model,
)

NS_PER_S = 1_000_000_000
# limited_by of the driver's own commands (besides the allocator's and the interlocks' names)
CALIBRATING = "calibrating"        # a calibration procedure commands the pump
FAILSAFE = "failsafe"              # a failsafe's action (the reason: failsafe_reason)
NO_COMMAND = "no_command"          # no ballast command yet: holding
NOT_ACTIVE = "not_active"          # the lifecycle node is not active: holding
UNO_DRAIN = "uno_autonomy_drain"   # the Uno was draining by itself at start: go on
AUTONOMY_DRAINS = (1, 2)           # UnoTelemetry AUTONOMY_LINK_LOSS_DRAIN, _GUARD_DRAIN
BALLAST_TOPIC = "ballast/command"
HOLD = BallastRequest(Mode.IDLE)
ASCEND = BallastRequest(Mode.EMERGENCY_SURFACE)


def limits_overrides(params: dict[str, Any]) -> dict[str, float]:
    """limits.* parameters that differ from AllocatorTuning's defaults (so a profile's driver
    section is not silently overridden by untouched defaults)."""
    defaults = default_tuning()
    out = {}
    for key, value in params.items():
        if key.startswith("limits."):
            name = key.removeprefix("limits.")
            if float(value) != defaults.get(name):
                out[name] = float(value)
    return out


class DriverCore(CalibrationRunner):
    """Thread-safe (one lock): callbacks may come from executor and serial threads."""

    def __init__(self, profile: VehicleProfile, params: dict[str, Any],
                 calibration: Calibration, wall_clock: Callable[[], float] = time.monotonic):
        self.profile = profile
        self.params = params
        self.limits = DriverLimits.from_profile(profile, limits_overrides(params))
        self.calibration = calibration
        self.wall_clock = wall_clock
        self.command_timeout_ns = int(params["command_timeout_s"] * NS_PER_S)
        self.diagnostics_period_ns = int(params["diagnostics_period_s"] * NS_PER_S)
        self.stale_request = ASCEND if params["failsafe_action"] == "drain" else HOLD
        w0 = params["initial_water_mass_kg"]
        self.initial_water_mass_kg = profile.initial_water_mass_kg if w0 < 0.0 else w0
        self.failsafe_config = from_flat(FailsafeConfig, params, "failsafe.")
        self.monitor = FailsafeMonitor(self.failsafe_config)
        self.authority = CommandAuthority()
        self.drop_weight = DropWeightPolicy.from_params(params, self.limits)
        self.scale = BallastScale(self.limits.tank_empty_water_mass_kg,
                                  profile.neutral_water_mass_kg,
                                  self.limits.tank_full_water_mass_kg)
        self._lock = threading.RLock()
        self.events: deque[str] = deque(maxlen=100)   # for the node's log
        self._apply_pump_curve()               # pump curve, allocator, no-return envelope
        self.proof = DrainProof(from_flat(PumpProofConfig, params, "pump_proof."), self.allocator,
                                self.scale.neutral_kg, self.scale.empty_kg, self.events)
        self._build_converter()
        self.armed = True                      # the lifecycle node disarms until activated
        self.last_ballast_ns: int | None = None
        self.last_ballast_request: BallastRequest | None = None
        self.stale_active = False
        self.failsafe_count = 0                # stale_commands failsafes since start
        self.uno_drain_seen = False
        self.refused_commands = 0              # authority refusals
        self.ignored_during_calibration = 0
        self._last_cmd: ActuatorCommand | None = None
        self._last_reading = TankReading(math.nan, math.nan, math.nan)
        self._last_frame: RawTelemetry | None = None
        self._last_frame_wall: float | None = None
        self._last_pressure: PressureEstimate | None = None
        self._last_tank: TankEstimate | None = None
        self._last_diag_ns: int | None = None
        self._diag_rejected = 0
        self.pump_energy_j = 0.0
        self._init_calibration()

    def _apply_pump_curve(self) -> None:
        """The pump curve (the calibration record's if it has one, Fig. 6a) everywhere it is
        used: the allocator and its pulse sizer, the energy estimate, the no-return envelope."""
        self.pump = pump_model(self.profile, self.calibration)
        sizer = PulseSizer(HydraulicCircuit(self.profile.valves, self.pump),
                           BallastTank.from_params(self.profile.tank), self.limits)
        if getattr(self, "allocator", None) is None:
            self.allocator = BallastAllocator(self.profile, limits=self.limits,
                                              pump=self.pump, sizer=sizer)
        else:
            self.allocator.pump, self.allocator.sizer = self.pump, sizer
        self.recovery = NoReturnGuard(self.profile, self.calibration,
                                      from_flat(NoReturnConfig, self.params, "no_return."))

    def _build_converter(self, keep_mass: bool = False) -> None:
        p = self.params
        model = sensor_model(self.profile, self.limits, self.calibration, p["adc_conversion"])
        if keep_mass:
            mass, var = self.converter.flow.water_mass_kg, self.converter.flow.variance_kg2
        else:
            mass, var = self.initial_water_mass_kg, p["initial_water_mass_std_kg"] ** 2
        flow = FlowIntegrator(model, mass, var, p["flow_pulse_sigma_fraction"],
                              p["initial_water_at"])
        old = getattr(self, "converter", None)
        self.converter = TelemetryConverter(model, flow, self.profile.limits.sensor_max_depth_m,
                                            self.failsafe_config.out_of_range_margin_m)
        if keep_mass and old is not None:
            flow.continue_from(old.flow)
            self.converter.last_valid = old.last_valid

    # -- lifecycle ------------------------------------------------------------------------
    def arm(self) -> None:
        with self._lock:
            self.armed = True
            self.events.append("armed: ballast commands are obeyed")

    def disarm(self) -> None:
        with self._lock:
            self.armed = False
            self.events.append("disarmed: holding (pump off, valves closed)")

    # -- which request is in force -------------------------------------------------------------
    @property
    def failsafe_active(self) -> bool:
        return self.stale_active or bool(self.monitor.latched)

    @property
    def failsafe_reason(self) -> str:
        reasons = self.monitor.reasons + ([STALE_COMMANDS] if self.stale_active else [])
        return ",".join(reasons)

    def stale(self, stamp_ns: int) -> bool:
        return (self.last_ballast_ns is None
                or stamp_ns - self.last_ballast_ns > self.command_timeout_ns)

    def _forced(self, stamp_ns: int) -> tuple[BallastRequest | None, str]:
        """(the driver's own request and its label) or (None, '') for the owner's."""
        if not self.armed:
            return HOLD, NOT_ACTIVE
        if self.monitor.latched or self.drop_weight.released:
            return ASCEND, FAILSAFE if self.monitor.latched else "drop_weight_released"
        if self.last_ballast_ns is None:
            return (ASCEND, UNO_DRAIN) if self.uno_drain_seen else (HOLD, NO_COMMAND)
        if self.stale(stamp_ns):
            if not self.stale_active:
                self.stale_active = True
                self.failsafe_count += 1
                owner = self.authority.release()
                self.events.append(f"failsafe {STALE_COMMANDS}: no valid ballast command for "
                                   f"> {self.params['command_timeout_s']} s, action "
                                   f"{self.params['failsafe_action']}; ownership of "
                                   f"{owner or '<none>'} released")
            return self.stale_request, FAILSAFE
        return (HOLD, PUMP_PROOF) if self.proof.forcing else (None, "")

    def _allocate(self, stamp_ns: int, t_s: float) -> tuple[ActuatorCommand, str, bool]:
        """The command now: (command, limited_by, forced)."""
        forced, label = self._forced(stamp_ns)
        if forced is not None:
            self.allocator.force(forced)
        elif self.allocator.request != self.last_ballast_request:
            self.allocator.force(self.last_ballast_request)   # back from a driver mode
        cmd, limited = self.allocator.update(self._last_reading, t_s)
        if limited == PUMP_UNPROVEN:
            self.proof.want(t_s)               # a fill past the ceiling: prove the drain path
        cmd = self.drop_weight.apply(cmd)
        return cmd, (limited or label) if forced is not None else limited, forced is not None

    def _take_pulse(self, t_s: float) -> Pulse | None:
        """The pulse the allocator started (once); the proof watches drain pump pulses."""
        pulse = self.allocator.take_pulse()
        if pulse is not None and self._last_pressure is not None:
            self.proof.on_pulse(pulse, t_s, self._last_reading, self.converter.flow,
                                self._last_pressure.depth_m)
        return pulse

    # -- inputs ---------------------------------------------------------------------------
    def on_ballast(self, request: BallastRequest, stamp_ns: int, claimed: str = "",
                   publishers: Sequence[str] | None = None, topic: str = BALLAST_TOPIC
                   ) -> StampedCommand | None:
        """A ballast command arrived: judge its source (``publishers``: the topic's, from the
        graph; None: no authority check), allocate it, answer with its own stamp. None: the
        command is refused and nothing is to be published."""
        with self._lock:
            if self.procedure is not None and not self.procedure.done:
                self.ignored_during_calibration += 1
                return StampedCommand(self._last_cmd or IDLE, stamp_ns, CALIBRATING)
            emergency = int(request.mode) == Mode.EMERGENCY_SURFACE
            t_s = stamp_ns / NS_PER_S
            source = claimed
            if publishers is not None:
                verdict = self.authority.judge(topic, claimed, publishers, emergency, t_s)
                if not verdict.accepted:
                    self.refused_commands += 1
                    return None
                source = verdict.source
                if verdict.from_other and self.monitor.latch(
                        EMERGENCY_FROM_OTHER, t_s, f"from {source or '<unknown>'}"):
                    self.events.append(f"failsafe {EMERGENCY_FROM_OTHER}: emergency surface "
                                       f"from {source or '<unknown>'} (owner "
                                       f"{self.authority.owner or '<none>'}); latched")
            reason = (self.allocator.submit(request) if self.armed
                      else self.allocator.validate(request))
            if not reason:   # only a valid command proves the controller is alive
                self.last_ballast_ns = stamp_ns
                self.last_ballast_request = (self.allocator.request if self.armed
                                             else request)
                if self.stale_active:
                    self.events.append(f"{STALE_COMMANDS} cleared: commands from "
                                       f"{source or '<unknown>'}")
                self.stale_active = False
            cmd, limited, _ = self._allocate(stamp_ns, t_s)
            if reason:
                limited = REJECTED
            self._last_cmd = cmd
            return StampedCommand(cmd, stamp_ns, limited, self._take_pulse(t_s))

    def _setpoint_stamp_ns(self) -> int:
        return self._last_frame.exact_stamp_ns if self._last_frame is not None else 0

    def on_percent(self, percent: float, publishers: Sequence[str] | None,
                   topic: str = "ballast/percent_command") -> StampedCommand | None:
        """A ballast percent command (actuator_level scale) as a TARGET_MASS request, stamped
        with the last telemetry stamp (std_msgs carries no stamp)."""
        with self._lock:
            why = self.scale.check_percent(percent)
            if why:
                st = self.allocator.status
                st.rejected_count += 1
                st.last_reject_reason = why
                return StampedCommand(self._last_cmd or IDLE, self._setpoint_stamp_ns(),
                                      REJECTED)
            request = BallastRequest(Mode.TARGET_MASS,
                                     target_water_mass_kg=self.scale.percent_to_mass_kg(percent))
            return self.on_ballast(request, self._setpoint_stamp_ns(), "", publishers, topic)

    def on_water_setpoint(self, water_mass_kg: float, publishers: Sequence[str] | None,
                          topic: str = "ballast/water_mass_setpoint") -> StampedCommand | None:
        with self._lock:
            request = BallastRequest(Mode.TARGET_MASS, target_water_mass_kg=water_mass_kg)
            return self.on_ballast(request, self._setpoint_stamp_ns(), "", publishers, topic)

    def check_publishers(self, publishers_by_topic: dict[str, Sequence[str]]) -> None:
        """Release the owner when it publishes on none of the command topics any more."""
        with self._lock:
            owner = self.authority.owner
            if self.authority.owner_gone(publishers_by_topic):
                self.events.append(f"owner {owner} left the graph: ownership released")

    def clear_failsafe(self) -> tuple[bool, str]:
        """The operator's clear: releases the latches whose condition is gone."""
        with self._lock:
            cleared, held = self.monitor.clear()
            if held:
                msg = (f"still held (condition present): {', '.join(held)}"
                       + (f"; cleared: {', '.join(cleared)}" if cleared else ""))
                ok = False
            else:
                msg = f"cleared: {', '.join(cleared)}" if cleared else "no failsafe latched"
                ok = True
            self.events.append(f"clear_failsafe: {msg}")
            return ok, msg

    def release_drop_weight(self) -> tuple[bool, str]:
        """The operator's release (irreversible): every command from now carries it."""
        with self._lock:
            return self.drop_weight.operator_release(self._last_frame, self.events)

    def _pump_power_w(self, cmd: ActuatorCommand | None, reading: TankReading) -> float:
        """P_el of the pump model for a command at the head of ``reading`` [W]."""
        if cmd is None or cmd.pump_direction == 0 or not math.isfinite(
                reading.sea_pressure_pa + reading.tank_air_pressure_pa):
            return 0.0
        head = pump_head_pa(cmd.pump_direction, reading)
        q = self.pump.flow_m3ps(cmd.pump_voltage_v, head)
        return self.pump.electrical_power_w(cmd.pump_voltage_v, q, head)

    def on_telemetry(self, frame: RawTelemetry) -> TelemetryOutput:
        with self._lock:
            stamp_ns = frame.exact_stamp_ns
            wall = self.wall_clock()
            pressure, tank = self.converter.convert(frame)
            valid = self.converter.in_range
            sea_pa = (pressure.absolute_pa if valid else self._last_reading.sea_pressure_pa)
            if not math.isfinite(sea_pa):      # never a valid reading yet: assume the
                sea_pa = self.limits.atmospheric_pressure_pa   # surface (drains the most)
            depth_m = pressure.depth_m if valid else math.nan
            if valid:
                self.recovery.update(frame.stamp_s, depth_m, tank.water_mass_kg,
                                     math.sqrt(pressure.depth_variance_m2))
            self.proof.on_frame(frame, self.converter.flow, sea_pa, tank.air_pressure_pa)
            reading = TankReading(tank.water_mass_kg, sea_pa, tank.air_pressure_pa,
                                  self.recovery.state.fill_allowance_kg,
                                  self.proof.allowance_kg(frame.stamp_s,
                                                          tank.water_mass_kg, depth_m))
            if self._last_frame is not None:   # energy of the interval under the last command
                dt_s = max(0.0, frame.stamp_s - self._last_frame.stamp_s)
                self.pump_energy_j += self._pump_power_w(self._last_cmd, reading) * dt_s
            last = self._last_cmd or IDLE
            facts = frame_facts(frame, pressure, valid, reading, self.pump,
                                self.converter.flow, self.allocator.status.pulse_active
                                or last.fill_valve_open or last.drain_valve_open,
                                self.proof.dead)
            for reason in self.monitor.on_frame(facts, wall):
                self.events.append(f"failsafe {reason}: "
                                   f"{self.monitor.latched[reason].detail}; ascending")
            self.drop_weight.on_frame(facts, frame, reading, self.recovery.state,
                                      self.monitor.latched, self.pump,
                                      self.converter.flow.model.pulse_mass_kg, self.events)
            if self.last_ballast_ns is None and frame.autonomy_state in AUTONOMY_DRAINS \
                    and not self.uno_drain_seen:
                self.uno_drain_seen = True
                self.events.append(f"the Uno is draining by itself (autonomy "
                                   f"{frame.autonomy_state}): the drain goes on until a "
                                   "ballast command comes")
            self._last_reading, self._last_frame = reading, frame
            self._last_frame_wall = wall
            self._last_pressure, self._last_tank = (pressure if valid else
                                                    self._last_pressure), tank
            out: StampedCommand | None = None
            if self.procedure is not None and not self.procedure.done:
                # an operator's calibration at the surface: not held to the drain proof
                cmd = self.procedure.step(frame, replace(reading, proof_allowance_kg=math.inf))
                if self.procedure.done:
                    self.procedure_done.set()
                out = StampedCommand(cmd, stamp_ns, CALIBRATING)
            else:
                cmd, limited, forced = self._allocate(stamp_ns, frame.stamp_s)
                if limited == PUMP_PROOF and valid:
                    self.proof.start(frame.stamp_s, reading, self.converter.flow,
                                     pressure.depth_m, self.last_ballast_request)
                pulse = self._take_pulse(frame.stamp_s)
                if forced or not valid:
                    out = StampedCommand(cmd, stamp_ns, limited, pulse)
                elif cmd != self._last_cmd or pulse is not None:
                    out = StampedCommand(cmd, self.last_ballast_ns, limited, pulse)
            if out is not None:
                self._last_cmd = out.command
            limited = out.limited_by if out is not None else self.allocator.status.limited_by
            return TelemetryOutput(stamp_ns, pressure, tank, out,
                                   self._actuators(frame, reading, limited), valid,
                                   self.scale.mass_to_percent(tank.water_mass_kg))

    def _actuators(self, frame: RawTelemetry, reading: TankReading, limited_by: str
                   ) -> ActuatorEstimate:
        applied, st = self._last_cmd or IDLE, self.allocator.status
        return ActuatorEstimate(
            applied, self._pump_power_w(applied, reading), self.pump_energy_j,
            limited_by, self.failsafe_active, st.rejected_count,
            st.pulse_active or frame.pulse_state != 0, st.last_step_id or 0,
            st.last_step_mass_kg, self.failsafe_reason, frame.autonomy_state,
            frame.guard_level, self.authority.owner, self.recovery.state.margin_m,
            self.drop_weight.released or frame.drop_weight_state != 0, self.drop_weight.reason,
            st.pulses_started, st.pulse_mass_kg, st.pulse_flow_start_s, st.pulse_flow_s)

    def on_wall_tick(self) -> StampedCommand | None:
        """The wall clock (no telemetry needed): a depth_stale failsafe fires here, and while
        no telemetry comes its drain command is produced here."""
        with self._lock:
            wall = self.wall_clock()
            for reason in self.monitor.on_wall_clock(wall):
                self.events.append(f"failsafe {reason}: "
                                   f"{self.monitor.latched[reason].detail}; ascending")
            frame, since = self._last_frame, self._last_frame_wall
            if (frame is None or since is None or not self.armed or
                    wall - since <= self.failsafe_config.depth_stale_s):
                return None
            t_s = frame.stamp_s + (wall - since)
            cmd, limited, _ = self._allocate(frame.exact_stamp_ns + int(
                (wall - since) * NS_PER_S), t_s)
            self._last_cmd = cmd
            return StampedCommand(cmd, frame.exact_stamp_ns, limited)

    def diagnostics_due(self, stamp_ns: int) -> bool:
        with self._lock:
            if self._last_diag_ns is None or stamp_ns < self._last_diag_ns or \
                    stamp_ns - self._last_diag_ns >= self.diagnostics_period_ns:
                self._last_diag_ns = stamp_ns
                return True
            return False

    def diagnostics(self, link: LinkHealth) -> list[DiagStatus]:
        with self._lock:
            return driver_diagnostics(self, link)

    def take_events(self) -> list[str]:
        with self._lock:
            out = list(self.events)
            self.events.clear()
            return out
