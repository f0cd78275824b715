"""Calibration procedures run by the driver (the ``calibrate`` service): the part of
``DriverCore`` that starts a procedure, feeds it (``on_telemetry`` steps it) and stores its
result. No ROS in here."""
from __future__ import annotations

import threading

from vbs_sim.calibration import CalibrationError, save_calibration

from vbs_drivers import calibration_procedures as procedures


class CalibrationRunner:
    """Mixin of DriverCore (uses its lock, params, profile, converter, allocator)."""

    def _init_calibration(self) -> None:
        self.procedure: procedures.CalibrationProcedure | None = None
        self.procedure_done = threading.Event()

    def start_calibration(self, kind: int, known_volume_l: float, duration_s: float
                          ) -> procedures.CalibrationProcedure:
        p = self.params
        with self._lock:
            if self.procedure is not None and not self.procedure.done:
                raise CalibrationError(f"a {procedures.KIND_NAMES[self.procedure.kind]} "
                                       "calibration is already running")
            if not self.armed:      # the procedures run the pump: nothing before activate
                raise CalibrationError("the driver is not active (lifecycle): activate it "
                                       "before calibrating")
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

