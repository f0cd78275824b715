"""Calibration procedures of the driver's sensors and pump (the ``calibrate`` service).

Three procedures, each fed the telemetry stream (sim or serial backend alike) and telling the
driver which pump command to send meanwhile; each stores its result in the unit's calibration
record (``vbs_sim.calibration.Calibration``, saved to ``calibration_file``):
- ``PressureZero`` (eq. 10's V_offset, "calibrated at the initial stage"): with the vehicle at
  the surface (gauge pressure 0), V_offset = mean of the sensor voltages over the window, read
  through the driver's own ADC conversion (``SensorModel.counts_to_voltage``: the unbiased
  bin centre by default, issue 11), so the stored zero is consistent with the depths;
  its variance is the standard error of that mean (plus the quantisation floor when the
  samples do not vary);
- ``FlowPulses`` (flow-sensor pulses per litre): the fill pump runs at its nominal voltage for
  the window and the pulses are counted; K = pulses / known volume, where the known volume is
  what that run moves, measured independently (e.g. weighing the vehicle before and after);
- ``PumpCurveProcedure`` (pump flow-vs-voltage curve, paper Fig. 6a): the pump runs at each
  voltage step for a fixed time; the flow of a step is (pulses after the settle time) / K /
  time, as a mass rate.
"""
from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass

from vbs_sim.calibration import Calibration, CalibrationError
from vbs_sim.plant import IDLE, ActuatorCommand

from vbs_drivers.allocator import SEQUENCING, BallastAllocator
from vbs_drivers.interlocks import TankReading, pump_head_pa
from vbs_drivers.telemetry import RawTelemetry, SensorModel
from vbs_sim import sensors

KIND_PRESSURE_ZERO = 0   # vbs_interfaces/Calibrate KIND_* mirrored as plain ints
KIND_FLOW_PULSES = 1
KIND_PUMP_CURVE = 2
KIND_NAMES = {KIND_PRESSURE_ZERO: "pressure_zero", KIND_FLOW_PULSES: "flow_pulses",
              KIND_PUMP_CURVE: "pump_curve"}


def _now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


@dataclass
class CalibrationResult:
    success: bool
    message: str
    values: list[float]


class CalibrationProcedure:
    """Base: ``step(frame, reading)`` -> the pump command for now; ``result`` once done."""

    kind: int = -1

    def __init__(self, model: SensorModel, allocator: BallastAllocator):
        self.model = model
        self.allocator = allocator
        self.result: CalibrationResult | None = None
        self._t0: float | None = None

    @property
    def done(self) -> bool:
        return self.result is not None

    @property
    def expected_duration_s(self) -> float:
        raise NotImplementedError

    def _elapsed(self, frame: RawTelemetry) -> float:
        if self._t0 is None:
            self._t0 = frame.stamp_s
        return frame.stamp_s - self._t0

    def step(self, frame: RawTelemetry, reading: TankReading) -> ActuatorCommand:
        raise NotImplementedError

    def abort(self, message: str) -> None:
        if self.result is None:
            self.result = CalibrationResult(False, message, [])

    def apply(self, cal: Calibration) -> None:
        """Store a successful result into ``cal``."""
        raise NotImplementedError


class PressureZero(CalibrationProcedure):
    """V_offset (eq. 10) from the sensor voltage at the surface, pump off, valves closed."""

    kind = KIND_PRESSURE_ZERO

    def __init__(self, model: SensorModel, allocator: BallastAllocator, duration_s: float):
        super().__init__(model, allocator)
        self.duration_s = duration_s
        self._volts: list[float] = []
        self._samples = 0
        self.offset_v = math.nan
        self.variance_v2 = math.nan

    @property
    def expected_duration_s(self) -> float:
        return self.duration_s

    def step(self, frame: RawTelemetry, reading: TankReading) -> ActuatorCommand:
        elapsed = self._elapsed(frame)
        if self.done:
            return IDLE
        # the conversion the driver reads depths with (bin centre, or eq. 9): V_offset is
        # then the transducer's zero as that conversion sees it (issue 11)
        self._volts.append(self.model.counts_to_voltage(frame.pressure_adc))
        self._samples += max(1, frame.pressure_adc_samples)
        if elapsed >= self.duration_s:
            self._finish()
        cmd, _ = self.allocator.direct(0, 0.0, reading, frame.stamp_s)
        return cmd

    def _finish(self) -> None:
        n = len(self._volts)
        if n < 2:
            self.result = CalibrationResult(False, f"only {n} telemetry frame(s) in "
                                            f"{self.duration_s} s: need at least 2", [])
            return
        mean = sum(self._volts) / n
        var = sum((v - mean) ** 2 for v in self._volts) / (n - 1)
        q = self.model.volts_per_count
        # standard error of the mean, floored by the quantisation of one mean reading
        var_mean = max(var / n, q * q / 12.0 / max(1, self._samples))
        self.offset_v, self.variance_v2 = mean, var_mean
        self.result = CalibrationResult(
            True, f"V_offset = {mean:.5f} V (std error {math.sqrt(var_mean) * 1e3:.3f} mV, "
                  f"{n} frames, {self._samples} samples); assumes the port is at the surface",
            [mean])

    def apply(self, cal: Calibration) -> None:
        cal.pressure_offset_v = self.offset_v
        cal.pressure_offset_variance_v2 = self.variance_v2
        cal.pressure_offset_samples = self._samples
        cal.updated[KIND_NAMES[self.kind]] = _now_iso()


class _PulseWindow:
    """Pulses counted over a window (unsigned counter, uint32 wrap handled)."""

    def __init__(self) -> None:
        self.first: int | None = None
        self.last: int | None = None
        self.t_first = math.nan
        self.t_last = math.nan

    def add(self, frame: RawTelemetry) -> None:
        if self.first is None:
            self.first, self.t_first = frame.flow_pulses, frame.stamp_s
        self.last, self.t_last = frame.flow_pulses, frame.stamp_s

    @property
    def pulses(self) -> int:
        if self.first is None or self.last is None:
            return 0
        return (self.last - self.first) % 2 ** 32

    @property
    def duration_s(self) -> float:
        return self.t_last - self.t_first if self.first is not None else 0.0


class FlowPulses(CalibrationProcedure):
    """Pulses per litre: fill at the nominal voltage for ``duration_s``, K = pulses / volume."""

    kind = KIND_FLOW_PULSES

    def __init__(self, model: SensorModel, allocator: BallastAllocator, known_volume_l: float,
                 duration_s: float, voltage_v: float):
        super().__init__(model, allocator)
        if not (math.isfinite(known_volume_l) and known_volume_l > 0.0):
            raise CalibrationError(f"known_volume_l = {known_volume_l!r} L must be > 0")
        self.known_volume_l = known_volume_l
        self.duration_s = duration_s
        self.voltage_v = voltage_v
        self._window = _PulseWindow()
        self.pulses_per_litre = math.nan

    @property
    def expected_duration_s(self) -> float:
        return self.duration_s

    def step(self, frame: RawTelemetry, reading: TankReading) -> ActuatorCommand:
        elapsed = self._elapsed(frame)
        if self.done:
            cmd, _ = self.allocator.direct(0, 0.0, reading, frame.stamp_s)
            return cmd
        self._window.add(frame)
        running = elapsed < self.duration_s
        cmd, limited = self.allocator.direct(1 if running else 0, self.voltage_v, reading,
                                             frame.stamp_s)
        if running and limited and limited != SEQUENCING:
            self.abort(f"interlock {limited} stopped the fill after {elapsed:.1f} s")
        elif not running and cmd.pump_direction == 0 and not cmd.fill_valve_open:
            # the valve has closed: no more pulses can come from this run
            n = self._window.pulses
            if n == 0:
                self.result = CalibrationResult(False, "no flow pulses counted", [])
            else:
                self.pulses_per_litre = n / self.known_volume_l
                self.result = CalibrationResult(
                    True, f"{n} pulses for {self.known_volume_l} L: "
                          f"{self.pulses_per_litre:.2f} pulses/L", [self.pulses_per_litre])
        return cmd

    def apply(self, cal: Calibration) -> None:
        cal.pulses_per_litre = self.pulses_per_litre
        cal.flow_pulses_counted = self._window.pulses
        cal.updated[KIND_NAMES[self.kind]] = _now_iso()


class PumpCurveProcedure(CalibrationProcedure):
    """Fig. 6a: water mass rate at each pump voltage (fill if the tank is below half, else
    drain); the flow of a step is measured after its settle time."""

    kind = KIND_PUMP_CURVE

    def __init__(self, model: SensorModel, allocator: BallastAllocator,
                 voltages_v: list[float], step_s: float, settle_s: float,
                 pulses_per_litre: float, water_mass_kg: float):
        super().__init__(model, allocator)
        lim = allocator.limits
        for v in voltages_v:
            if not lim.pump_min_voltage_v <= v <= lim.pump_max_voltage_v:
                raise CalibrationError(f"pump curve voltage {v} V is outside the pump's "
                                       f"[{lim.pump_min_voltage_v}, {lim.pump_max_voltage_v}] V")
        if not voltages_v:
            raise CalibrationError("pump_curve_voltages_v is empty")
        self.voltages_v = list(voltages_v)
        self.step_s, self.settle_s = step_s, settle_s
        self.pulses_per_litre = pulses_per_litre
        half = 0.5 * (lim.tank_empty_water_mass_kg + lim.tank_full_water_mass_kg)
        self.direction = 1 if water_mass_kg < half else -1
        self._index = 0
        self._step_t0: float | None = None
        self._window = _PulseWindow()
        self._heads: list[float] = []
        self.flow_kgps: list[float] = []
        self.head_pa: list[float] = []

    @property
    def expected_duration_s(self) -> float:
        return len(self.voltages_v) * self.step_s

    def step(self, frame: RawTelemetry, reading: TankReading) -> ActuatorCommand:
        if self.done:
            cmd, _ = self.allocator.direct(0, 0.0, reading, frame.stamp_s)
            return cmd
        if self._step_t0 is None:
            self._step_t0 = frame.stamp_s
        in_step = frame.stamp_s - self._step_t0
        if in_step >= self.settle_s:
            self._window.add(frame)
            self._heads.append(pump_head_pa(self.direction, reading))
        if in_step >= self.step_s:
            self._close_step()
            if self._index >= len(self.voltages_v):
                self._finish()
                cmd, _ = self.allocator.direct(0, 0.0, reading, frame.stamp_s)
                return cmd
            self._step_t0 = frame.stamp_s
        cmd, limited = self.allocator.direct(self.direction, self.voltages_v[self._index],
                                             reading, frame.stamp_s)
        if limited and limited != SEQUENCING:
            self.abort(f"interlock {limited} stopped the pump at "
                       f"{self.voltages_v[self._index]} V (step {self._index + 1})")
        return cmd

    def _close_step(self) -> None:
        w = self._window
        dt = w.duration_s
        rate = (w.pulses / self.pulses_per_litre * sensors.M3_PER_LITRE
                * self.model.water_density_kgpm3 / dt) if dt > 0.0 else math.nan
        self.flow_kgps.append(self.direction * rate)
        self.head_pa.append(sum(self._heads) / len(self._heads) if self._heads else math.nan)
        self._window, self._heads = _PulseWindow(), []
        self._index += 1

    def _finish(self) -> None:
        if any(not math.isfinite(q) for q in self.flow_kgps):
            self.result = CalibrationResult(False, "a step had no telemetry after its settle "
                                            "time: lengthen pump_curve_step_s", [])
            return
        pairs = [x for v, q in zip(self.voltages_v, self.flow_kgps, strict=True) for x in (v, q)]
        text = ", ".join(f"{v:.1f} V: {q * 60:.3f} kg/min"
                         for v, q in zip(self.voltages_v, self.flow_kgps, strict=True))
        self.result = CalibrationResult(True, f"pump curve ({'fill' if self.direction > 0 else 'drain'}): "
                                        f"{text}", pairs)

    def apply(self, cal: Calibration) -> None:
        cal.pump_curve_voltage_v = list(self.voltages_v)
        cal.pump_curve_flow_kgps = list(self.flow_kgps)
        cal.pump_curve_head_pa = list(self.head_pa)
        cal.updated[KIND_NAMES[self.kind]] = _now_iso()
