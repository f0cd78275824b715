"""The unit's calibration record and its YAML file (``calibration_file`` of the driver).

What the driver's calibration procedures (``vbs_drivers.calibration_procedures``) measure:
the pressure transducer's V_offset (eq. 10) with its variance, the flow sensor's pulses per
litre, and the pump's flow-vs-voltage curve (paper Fig. 6a) with the head of each point. A
missing file = nothing calibrated: the profile's values are used (``None`` / empty lists);
``vbs_sim.pump.pump_model`` turns the curve into the calibrated pump.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

FILE_VERSION = 1
OFFSET_RANGE_V = (0.0, 5.0)   # [V] the Uno's ADC input range (eq. 9, 5 V reference)
DEFAULT_CALIBRATION_FILE = Path("~/.config/vbs/calibration.yaml")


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

    @property
    def has_pump_curve(self) -> bool:
        """A measured pump curve needs at least two points."""
        return len(self.pump_curve_voltage_v) >= 2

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
    """The file for a ``calibration_file`` value ("" = the default path), ``~`` expanded."""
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
    tmp.write_text("# VBS unit calibration (vbs_sim.calibration); SI units\n"
                   + yaml.safe_dump(doc, sort_keys=False))
    tmp.replace(p)
    cal.path, cal.loaded = str(p), True
    return p
