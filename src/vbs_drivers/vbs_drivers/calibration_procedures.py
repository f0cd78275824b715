"""Calibration of the driver's sensors and pump, and the calibration file it loads at start-up.

Three procedures, each fed the telemetry stream (sim or serial backend alike) and telling the
driver which pump command to send meanwhile:
- pressure zero (eq. 10's V_offset, "calibrated at the initial stage"): with the vehicle at
  the surface (gauge pressure 0), V_offset = mean of the eq. 9 sensor voltages over the window;
  its variance is the standard error of that mean (plus the quantisation floor when the
  samples do not vary);
- flow-sensor pulses per litre: the fill pump runs at its nominal voltage for the window and
  the pulses are counted; K = pulses / known volume, where the known volume is what that run
  moves, measured independently (e.g. weighing the vehicle before and after);
- pump flow-vs-voltage curve (paper Fig. 6a): the pump runs at each voltage step for a fixed
  time; the flow of a step is (pulses after the settle time) / K / time, as a mass rate.
The file is YAML (``calibration_file``): absent file = nothing calibrated, profile values used.
"""
from __future__ import annotations

import datetime as _dt
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml
from vbs_sim.plant import ActuatorCommand

from vbs_drivers.allocator import BallastAllocator
from vbs_drivers.interlocks import TankReading
from vbs_drivers.telemetry import LITRE_M3, RawTelemetry, SensorModel
from vbs_sim import sensors

KIND_PRESSURE_ZERO = 0   # vbs_interfaces/Calibrate KIND_* mirrored as plain ints
KIND_FLOW_PULSES = 1
KIND_PUMP_CURVE = 2
KIND_NAMES = {KIND_PRESSURE_ZERO: "pressure_zero", KIND_FLOW_PULSES: "flow_pulses",
              KIND_PUMP_CURVE: "pump_curve"}
FILE_VERSION = 1
OFFSET_RANGE_V = (0.0, 5.0)   # [V] the Uno's ADC input range (eq. 9, 5 V reference)
DEFAULT_CALIBRATION_FILE = Path("~/.config/vbs/calibration.yaml")
IDLE = ActuatorCommand(pump_voltage_v=0.0, pump_direction=0, fill_valve_open=False,
                       drain_valve_open=False)


class CalibrationError(ValueError):
    """A calibration file or request is invalid; the message names the key."""


@dataclass
class Calibration:
    """Contents of the calibration file (None = not calibrated: the profile value is used)."""

    pressure_offset_v: float | None = None
    pressure_offset_variance_v2: float | None = None
    pressure_offset_samples: int | None = None
    pulses_per_litre: float | None = None
    flow_pulses_counted: int | None = None
    pump_curve_voltage_v: list[float] = field(default_factory=list)
    pump_curve_flow_kgps: list[float] = field(default_factory=list)   # + fills
    pump_curve_head_pa: list[float] = field(default_factory=list)     # head during each step
    updated: dict[str, str] = field(default_factory=dict)             # kind -> ISO time
    path: str = ""
    loaded: bool = False

    def summary(self) -> str:
        parts = [f"V_offset={self.pressure_offset_v:.4f} V" if self.pressure_offset_v
                 is not None else "V_offset=profile",
                 f"K={self.pulses_per_litre:.1f} pulses/L" if self.pulses_per_litre
                 is not None else "K=profile",
                 f"pump curve {len(self.pump_curve_voltage_v)} points"]
        return ", ".join(parts)


_FLOAT_KEYS = ("pressure_offset_v", "pressure_offset_variance_v2", "pulses_per_litre")
_INT_KEYS = ("pressure_offset_samples", "flow_pulses_counted")
_LIST_KEYS = ("pump_curve_voltage_v", "pump_curve_flow_kgps", "pump_curve_head_pa")


def resolve_calibration_path(path: str | Path) -> Path:
    return (Path(path) if str(path) else DEFAULT_CALIBRATION_FILE).expanduser()


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file; a missing file gives an empty (not loaded) Calibration."""
    p = resolve_calibration_path(path)
    if not p.exists():
        return Calibration(path=str(p), loaded=False)
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise CalibrationError(f"{p}: not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise CalibrationError(f"{p}: the top level must be a mapping")
    if doc.get("version") != FILE_VERSION:
        raise CalibrationError(f"{p}: version {doc.get('version')!r}, expected {FILE_VERSION}")
    cal = Calibration(path=str(p), loaded=True)
    for key in _FLOAT_KEYS:
        v = doc.get(key)
        if v is not None:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise CalibrationError(f"{p}: {key} = {v!r} is not a finite number")
            setattr(cal, key, float(v))
    for key in _INT_KEYS:
        v = doc.get(key)
        if v is not None:
            setattr(cal, key, int(v))
    for key in _LIST_KEYS:
        v = doc.get(key) or []
        if not isinstance(v, list) or not all(isinstance(x, (int, float)) for x in v):
            raise CalibrationError(f"{p}: {key} must be a list of numbers")
        setattr(cal, key, [float(x) for x in v])
    n = {len(cal.pump_curve_voltage_v), len(cal.pump_curve_flow_kgps),
         len(cal.pump_curve_head_pa)}
    if len(n) != 1:
        raise CalibrationError(f"{p}: pump_curve_voltage_v, pump_curve_flow_kgps and "
                               "pump_curve_head_pa must have the same length")
    if cal.pulses_per_litre is not None and cal.pulses_per_litre <= 0.0:
        raise CalibrationError(f"{p}: pulses_per_litre = {cal.pulses_per_litre} must be > 0")
    lo, hi = OFFSET_RANGE_V
    if cal.pressure_offset_v is not None and not lo <= cal.pressure_offset_v <= hi:
        raise CalibrationError(f"{p}: pressure_offset_v = {cal.pressure_offset_v} V is "
                               f"outside [{lo}, {hi}] V")
    cal.updated = {str(k): str(v) for k, v in (doc.get("updated") or {}).items()}
    return cal


def save_calibration(cal: Calibration, path: str | Path) -> Path:
    p = resolve_calibration_path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"version": FILE_VERSION}
    d = asdict(cal)
    for key in (*_FLOAT_KEYS, *_INT_KEYS, *_LIST_KEYS):
        doc[key] = d[key]
    doc["updated"] = dict(cal.updated)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text("# VBS driver calibration (vbs_drivers.calibration); SI units\n"
                   + yaml.safe_dump(doc, sort_keys=False))
    tmp.replace(p)
    cal.path, cal.loaded = str(p), True
    return p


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
        self._volts.append(sensors.adc_to_voltage(frame.pressure_adc, self.model.vref_v,
                                                  self.model.counts_max))   # eq. 9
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
        if running and limited and limited != "sequencing":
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


class PumpCurve(CalibrationProcedure):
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
            from vbs_drivers.interlocks import pump_head_pa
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
        if limited and limited != "sequencing":
            self.abort(f"interlock {limited} stopped the pump at "
                       f"{self.voltages_v[self._index]} V (step {self._index + 1})")
        return cmd

    def _close_step(self) -> None:
        w = self._window
        dt = w.duration_s
        rate = (w.pulses / self.pulses_per_litre * LITRE_M3 * self.model.water_density_kgpm3
                / dt) if dt > 0.0 else math.nan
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
