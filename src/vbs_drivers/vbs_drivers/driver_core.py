"""The driver's logic without ROS: ballast commands and telemetry in, actuator commands,
engineering-unit estimates and diagnostics out. The node only adapts messages to this.

Stamps are integer nanoseconds on the node's clock (sim or wall time). Actuator commands
carry the stamp they must be published with:
- on a ballast command: that command's stamp (lockstep: the plant waits for commands stamped
  >= its telemetry stamp, which the controller copied through the depth message);
- on telemetry while the controller is fresh: a command only when the allocator's output
  changed (an interlock fired, a valve finished settling), with the *last ballast* stamp, so
  the lockstep plant is not released before the controller has answered;
- on telemetry while ballast commands are stale (telemetry stamp - last ballast stamp >
  command_timeout_s), or none ever came, or a calibration runs: a command on every frame with
  the telemetry stamp, so the plant never stalls on a dead controller. Stale after commands
  had arrived = failsafe: the configured safe action (hold: pump off, valves closed; drain:
  emergency surface through the allocator, interlocks still apply). Before the first command
  the driver holds (it does not drain a vehicle nobody has commanded yet).
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any

from vbs_sim.calibration import Calibration, CalibrationError, save_calibration
from vbs_sim.plant import IDLE, ActuatorCommand
from vbs_sim.profile import VehicleProfile
from vbs_sim.pump import pump_model
from vbs_sim.tank import BallastTank
from vbs_uno.board import pump_voltage_for_pwm

from vbs_drivers import calibration_procedures as procedures
from vbs_drivers.allocator import REJECTED, BallastAllocator, BallastRequest, Mode
from vbs_drivers.backends.base import LinkHealth, Pulse
from vbs_drivers.interlocks import TankReading, pump_head_pa
from vbs_drivers.limits import DriverLimits, default_tuning
from vbs_drivers.telemetry import (
    FlowIntegrator,
    PressureEstimate,
    RawTelemetry,
    SensorModel,
    TankEstimate,
    TelemetryConverter,
)

NS_PER_S = 1_000_000_000
OK, WARN, ERROR, STALE = 0, 1, 2, 3   # diagnostic_msgs/DiagnosticStatus levels
# limited_by of the driver's own commands (besides the allocator's and the interlocks' names)
CALIBRATING = "calibrating"   # a calibration procedure commands the pump
FAILSAFE = "failsafe"         # ballast commands stale: the failsafe action
NO_COMMAND = "no_command"     # no ballast command yet: holding


@dataclass(frozen=True)
class StampedCommand:
    command: ActuatorCommand
    stamp_ns: int
    limited_by: str
    pulse: Pulse | None = None   # a timed pulse to start with it (MODE_MASS_STEP), sent once


@dataclass(frozen=True)
class DiagStatus:
    name: str
    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class ActuatorEstimate:
    """What the driver applies now, with the pump's electrical estimate (profile model)."""

    command: ActuatorCommand
    pump_power_w: float        # [W] at the present head (vbs_sim.pump.pump_model)
    pump_energy_j: float       # [J] since the driver started (telemetry time)
    limited_by: str
    failsafe_active: bool
    rejected_commands: int
    pulse_active: bool = False
    last_step_id: int = 0          # 0 also before any step (ActuatorState is uint32)
    last_step_mass_kg: float = 0.0


@dataclass(frozen=True)
class TelemetryOutput:
    stamp_ns: int
    pressure: PressureEstimate
    tank: TankEstimate
    command: StampedCommand | None
    actuators: ActuatorEstimate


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


def sensor_model(profile: VehicleProfile, limits: DriverLimits,
                 calibration: Calibration) -> SensorModel:
    """The conversion constants: the profile's, with V_offset and K from the calibration."""
    t, a = profile.sensor.transducer, profile.sensor.adc
    offset = calibration.pressure_offset_v
    offset_var = calibration.pressure_offset_variance_v2
    ppl = calibration.pulses_per_litre
    return SensorModel(
        vref_v=a.vref_v, counts_max=a.eq9_counts_max, slope_mpa_per_v=t.slope_mpa_per_v,
        offset_v=t.offset_v if offset is None else offset,
        offset_variance_v2=0.0 if offset_var is None else offset_var,
        noise_std_v=t.noise_std_v,
        atmospheric_pressure_pa=limits.atmospheric_pressure_pa,
        water_density_kgpm3=limits.water_density_kgpm3, gravity_mps2=limits.gravity_mps2,
        pulses_per_litre=profile.sensor.flow.pulses_per_litre if ppl is None else ppl,
        tank=BallastTank.from_params(profile.tank),
        tank_empty_water_mass_kg=limits.tank_empty_water_mass_kg,
        tank_full_water_mass_kg=limits.tank_full_water_mass_kg)


class DriverCore:
    """Thread-safe (one lock): callbacks may come from executor and serial threads."""

    def __init__(self, profile: VehicleProfile, params: dict[str, Any],
                 calibration: Calibration):
        self.profile = profile
        self.params = params
        self.limits = DriverLimits.from_profile(profile, limits_overrides(params))
        self.calibration = calibration
        # the pump curve (calibrated, Fig. 6a, if the file has one): allocator and energy
        self.pump = pump_model(profile, calibration)
        self.allocator = BallastAllocator(profile, limits=self.limits, pump=self.pump)
        self.command_timeout_ns = int(params["command_timeout_s"] * NS_PER_S)
        self.diagnostics_period_ns = int(params["diagnostics_period_s"] * NS_PER_S)
        self.failsafe_request = (BallastRequest(Mode.EMERGENCY_SURFACE)
                                 if params["failsafe_action"] == "drain"
                                 else BallastRequest(Mode.IDLE))
        w0 = params["initial_water_mass_kg"]
        self.initial_water_mass_kg = profile.initial_water_mass_kg if w0 < 0.0 else w0
        self._lock = threading.RLock()
        self._build_converter()
        self.last_ballast_ns: int | None = None
        self.last_ballast_request: BallastRequest | None = None
        self.failsafe_active = False
        self.failsafe_count = 0
        self.ignored_during_calibration = 0
        self._last_cmd: ActuatorCommand | None = None
        self._last_reading = TankReading(math.nan, math.nan, math.nan)
        self._last_frame: RawTelemetry | None = None
        self._last_pressure: PressureEstimate | None = None
        self._last_tank: TankEstimate | None = None
        self._last_diag_ns: int | None = None
        self._diag_rejected = 0
        self.pump_energy_j = 0.0
        self.procedure: procedures.CalibrationProcedure | None = None
        self.procedure_done = threading.Event()

    def _apply_pump_curve(self) -> None:
        """Use the calibration record's pump curve (if any) in the allocator and the energy
        estimate."""
        self.pump = pump_model(self.profile, self.calibration)
        self.allocator.pump = self.pump

    def _build_converter(self, keep_mass: bool = False) -> None:
        model = sensor_model(self.profile, self.limits, self.calibration)
        p = self.params
        if keep_mass:
            mass, var = self.converter.flow.water_mass_kg, self.converter.flow.variance_kg2
        else:
            mass, var = self.initial_water_mass_kg, p["initial_water_mass_std_kg"] ** 2
        flow = FlowIntegrator(model, mass, var, p["flow_pulse_sigma_fraction"])
        old = getattr(self, "converter", None)
        self.converter = TelemetryConverter(model, flow)
        if keep_mass and old is not None:
            flow.continue_from(old.flow)

    # -- inputs -------------------------------------------------------------------------
    def on_ballast(self, request: BallastRequest, stamp_ns: int) -> StampedCommand:
        """A ballast command arrived: allocate it, answer with its own stamp."""
        with self._lock:
            if self.procedure is not None and not self.procedure.done:
                self.ignored_during_calibration += 1
                cmd = self._last_cmd or IDLE
                return StampedCommand(cmd, stamp_ns, CALIBRATING)
            reason = self.allocator.submit(request)
            if not reason:   # only a valid command proves the controller is alive
                self.last_ballast_ns = stamp_ns
                self.last_ballast_request = self.allocator.request
                self.failsafe_active = False
            cmd, limited = self.allocator.update(self._last_reading, stamp_ns / NS_PER_S)
            if reason:
                limited = REJECTED
            self._last_cmd = cmd
            return StampedCommand(cmd, stamp_ns, limited, self.allocator.take_pulse())

    def stale(self, stamp_ns: int) -> bool:
        return (self.last_ballast_ns is None
                or stamp_ns - self.last_ballast_ns > self.command_timeout_ns)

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
            pressure, tank = self.converter.convert(frame)
            reading = TankReading(tank.water_mass_kg, pressure.absolute_pa, tank.air_pressure_pa)
            if self._last_frame is not None:   # energy of the interval under the last command
                dt_s = max(0.0, frame.stamp_s - self._last_frame.stamp_s)
                self.pump_energy_j += self._pump_power_w(self._last_cmd, reading) * dt_s
            self._last_reading, self._last_frame = reading, frame
            self._last_pressure, self._last_tank = pressure, tank
            t_s = frame.stamp_s
            out: StampedCommand | None = None
            if self.procedure is not None and not self.procedure.done:
                cmd = self.procedure.step(frame, reading)
                if self.procedure.done:
                    self.procedure_done.set()
                out = StampedCommand(cmd, stamp_ns, CALIBRATING)
            elif self.stale(stamp_ns):
                if self.last_ballast_ns is not None and not self.failsafe_active:
                    self.failsafe_active = True
                    self.failsafe_count += 1
                request = (self.failsafe_request if self.failsafe_active
                           else BallastRequest(Mode.IDLE))
                self.allocator.force(request)   # the driver's own, not a controller command
                cmd, limited = self.allocator.update(reading, t_s)
                out = StampedCommand(cmd, stamp_ns, limited or
                                     (FAILSAFE if self.failsafe_active else NO_COMMAND),
                                     self.allocator.take_pulse())
            else:
                cmd, limited = self.allocator.update(reading, t_s)
                pulse = self.allocator.take_pulse()
                if cmd != self._last_cmd or pulse is not None:
                    out = StampedCommand(cmd, self.last_ballast_ns, limited, pulse)
            if out is not None:
                self._last_cmd = out.command
            applied = self._last_cmd or IDLE
            st = self.allocator.status
            actuators = ActuatorEstimate(
                applied, self._pump_power_w(applied, reading), self.pump_energy_j,
                st.limited_by, self.failsafe_active, st.rejected_count,
                st.pulse_active or frame.pulse_state != 0,
                st.last_step_id or 0, st.last_step_mass_kg)
            return TelemetryOutput(stamp_ns, pressure, tank, out, actuators)

    def diagnostics_due(self, stamp_ns: int) -> bool:
        with self._lock:
            if self._last_diag_ns is None or stamp_ns < self._last_diag_ns or \
                    stamp_ns - self._last_diag_ns >= self.diagnostics_period_ns:
                self._last_diag_ns = stamp_ns
                return True
            return False

    # -- calibration ----------------------------------------------------------------------
    def start_calibration(self, kind: int, known_volume_l: float, duration_s: float
                          ) -> procedures.CalibrationProcedure:
        p = self.params
        with self._lock:
            if self.procedure is not None and not self.procedure.done:
                raise CalibrationError(f"a {procedures.KIND_NAMES[self.procedure.kind]} "
                                       "calibration is already running")
            model = self.converter.model
            if kind == procedures.KIND_PRESSURE_ZERO:
                proc = procedures.PressureZero(model, self.allocator, duration_s or
                                            p["calibration.pressure_zero_duration_s"])
            elif kind == procedures.KIND_FLOW_PULSES:
                proc = procedures.FlowPulses(model, self.allocator, known_volume_l,
                                          duration_s or p["calibration.flow_pulses_duration_s"],
                                          self.profile.pump.nominal_voltage_v)
            elif kind == procedures.KIND_PUMP_CURVE:
                proc = procedures.PumpCurveProcedure(
                    model, self.allocator, p["calibration.pump_curve_voltages_v"],
                    duration_s or p["calibration.pump_curve_step_s"],
                    p["calibration.pump_curve_settle_s"], model.pulses_per_litre,
                    self.converter.flow.water_mass_kg)
            else:
                raise CalibrationError(f"kind {kind} is not one of "
                                       f"{sorted(procedures.KIND_NAMES)} "
                                       f"({procedures.KIND_NAMES})")
            self.procedure = proc
            self.procedure_done.clear()
            return proc

    def finish_calibration(self, path: str) -> procedures.CalibrationResult:
        """Store a finished procedure's result in the file and use it from now on."""
        with self._lock:
            proc = self.procedure
            if proc is None:
                raise CalibrationError("no calibration has run")
            if not proc.done:
                proc.abort("timed out before the procedure finished")
            self.procedure = None
            result = proc.result
            if result.success:
                proc.apply(self.calibration)
                save_calibration(self.calibration, path)
                self._build_converter(keep_mass=True)
                self._apply_pump_curve()
            return result

    # -- diagnostics ----------------------------------------------------------------------
    def diagnostics(self, link: LinkHealth) -> list[DiagStatus]:
        with self._lock:
            st = self.allocator.status
            frame, tank, pressure = self._last_frame, self._last_tank, self._last_pressure
            out = []
            link_values = {
                "backend": link.backend, "state": link.state, "frames": str(link.frames),
                "malformed_lines": str(link.malformed_lines), "naks": str(link.naks),
                "timeouts": str(link.timeouts),
                "unmatched_replies": str(link.unmatched_replies),
                "reconnects": str(link.reconnects),
                "commands_sent": str(link.commands_sent),
                "seconds_since_frame": f"{link.seconds_since_frame:.3f}",
                "dropped_frames": str(self.converter.dropped_frames),
                "firmware_version": link.firmware_version, "last_error": link.last_error,
            }
            if frame is not None:
                link_values.update({
                    "firmware_failsafe": str(frame.failsafe_active),
                    "firmware_rejected_commands": str(frame.rejected_commands),
                    "pump_pwm": str(frame.pump_pwm),
                    "pump_voltage_v_from_pwm": f"{pump_voltage_for_pwm(frame.pump_pwm):.2f}"})
            if not link.connected:
                level, msg = ERROR, f"link {link.state}"
            elif frame is not None and frame.failsafe_active:
                level, msg = WARN, "firmware failsafe active"
            else:
                level, msg = OK, "streaming"
            out.append(DiagStatus("vbs_driver: link", level, msg, link_values))

            new_rejects = st.rejected_count - self._diag_rejected
            self._diag_rejected = st.rejected_count
            if self.failsafe_active:
                level, msg = WARN, (f"failsafe: ballast commands stale > "
                                    f"{self.params['command_timeout_s']} s, "
                                    f"action {self.params['failsafe_action']}")
            elif self.last_ballast_ns is None:
                level, msg = WARN, "no ballast command yet: holding"
            elif new_rejects:
                level, msg = WARN, f"{new_rejects} command(s) rejected: {st.last_reject_reason}"
            else:
                level, msg = OK, "commands fresh"
            out.append(DiagStatus("vbs_driver: commands", level, msg, {
                "accepted": str(st.accepted_count), "rejected": str(st.rejected_count),
                "last_reject_reason": st.last_reject_reason,
                "failsafe_active": str(self.failsafe_active),
                "failsafe_count": str(self.failsafe_count),
                "ignored_during_calibration": str(self.ignored_during_calibration),
                "limited_by": st.limited_by,
                "wanted_rate_kg_s": f"{st.wanted_rate_kg_s:.5f}",
                "allocated_rate_kg_s": f"{st.allocated_rate_kg_s:.5f}",
                "sequencer_phase": self.allocator.sequencer.state.phase.value}))

            names = sorted(st.active_interlocks)
            out.append(DiagStatus("vbs_driver: interlocks", WARN if names else OK,
                                  ", ".join(names) if names else "none active",
                                  {n: ",".join(str(d) for d in sorted(ds))
                                   for n, ds in st.active_interlocks.items()}))

            c = self.calibration
            model = self.converter.model
            out.append(DiagStatus(
                "vbs_driver: calibration", OK if c.loaded else WARN,
                ("loaded " + c.path if c.loaded else "no calibration file: profile values")
                + f" ({c.summary()})",
                {"file": c.path, "loaded": str(c.loaded),
                 "pressure_offset_v": f"{model.offset_v:.5f}",
                 "pulses_per_litre": f"{model.pulses_per_litre:.3f}",
                 "pump_curve_points": str(len(c.pump_curve_voltage_v)),
                 "allocator_pump_curve": type(self.allocator.pump).__name__,
                 **{f"updated_{k}": v for k, v in c.updated.items()},
                 "running": (procedures.KIND_NAMES[self.procedure.kind]
                             if self.procedure is not None else "")}))

            if pressure is not None and tank is not None:
                out.append(DiagStatus("vbs_driver: estimates", OK, "ok", {
                    "depth_m": f"{pressure.depth_m:.3f}",
                    "depth_std_m": f"{math.sqrt(pressure.depth_variance_m2):.4f}",
                    "pressure_pa": f"{pressure.absolute_pa:.1f}",
                    "water_mass_kg": f"{tank.water_mass_kg:.4f}",
                    "water_mass_std_kg": f"{math.sqrt(tank.water_mass_variance_kg2):.4f}",
                    "flow_counter_resets": str(self.converter.flow.counter_resets),
                    "unattributed_pulses": str(self.converter.flow.unattributed_pulses)}))
            return out
