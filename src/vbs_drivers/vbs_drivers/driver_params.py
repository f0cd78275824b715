"""The driver node's parameters: type, unit and allowed range of each (defaults: driver.yaml).

Plain Python (no rclpy): the node turns these into ParameterDescriptors, and
``validate_driver_params`` is the one check of a complete set of values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from vbs_drivers.limits import load_driver_config


class ParameterError(ValueError):
    """A driver parameter has a wrong type or is outside its range; names the parameter."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    kind: type                 # float, int, str, bool or list (of floats)
    unit: str
    lo: float | None = None    # inclusive numeric bounds (for lists: of every item)
    hi: float | None = None
    choices: tuple[str, ...] = ()
    doc: str = ""


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("backend", str, "-", choices=("sim", "serial"), doc="actuator/sensor backend"),
    ParamSpec("profile", str, "-", doc="vbs_sim profile name or YAML path"),
    ParamSpec("frame_id", str, "-", doc="frame of the depth pose"),
    ParamSpec("port", str, "-", doc="serial device"),
    ParamSpec("baud", int, "bit/s", 1200, 2_000_000),
    ParamSpec("calibration_file", str, "-", doc="calibration YAML ('' = default path)"),
    ParamSpec("command_timeout_s", float, "s", 0.05, 60.0),
    ParamSpec("failsafe_action", str, "-", choices=("hold", "drain")),
    ParamSpec("initial_water_mass_kg", float, "kg", -1.0, 1.0e4),
    ParamSpec("initial_water_mass_std_kg", float, "kg", 0.0, 10.0),
    ParamSpec("flow_pulse_sigma_fraction", float, "-", 0.0, 1.0),
    ParamSpec("pose_unknown_variance", float, "m^2", 1.0, 1.0e12),
    ParamSpec("diagnostics_period_s", float, "s", 0.05, 60.0),
    ParamSpec("link_timeout_s", float, "s", 0.05, 60.0),
    ParamSpec("limits.max_rate_command_kg_s", float, "kg/s", 1.0e-6, 100.0),
    ParamSpec("limits.valve_settle_s", float, "s", 0.0, 10.0),
    ParamSpec("limits.min_flow_deadband_fraction", float, "-", 0.0, 1.0),
    ParamSpec("limits.target_mass_tolerance_kg", float, "kg", 0.0, 10.0),
    ParamSpec("limits.target_mass_time_constant_s", float, "s", 1.0e-3, 1000.0),
    ParamSpec("serial.banner_timeout_s", float, "s", 0.1, 60.0),
    ParamSpec("serial.response_timeout_s", float, "s", 0.01, 10.0),
    ParamSpec("serial.heartbeat_period_s", float, "s", 0.05, 30.0),
    ParamSpec("serial.watchdog_ms", int, "ms", 200, 60000),
    ParamSpec("serial.telemetry_period_ms", int, "ms", 20, 10000),
    ParamSpec("serial.reconnect_initial_s", float, "s", 0.01, 60.0),
    ParamSpec("serial.reconnect_max_s", float, "s", 0.01, 600.0),
    ParamSpec("calibration.pressure_zero_duration_s", float, "s", 0.1, 600.0),
    ParamSpec("calibration.flow_pulses_duration_s", float, "s", 0.1, 3600.0),
    ParamSpec("calibration.pump_curve_voltages_v", list, "V", 0.0, 24.0),
    ParamSpec("calibration.pump_curve_step_s", float, "s", 0.1, 600.0),
    ParamSpec("calibration.pump_curve_settle_s", float, "s", 0.0, 60.0),
    ParamSpec("calibration.timeout_margin_s", float, "s", 1.0, 3600.0),
)
SPEC_BY_NAME = {s.name: s for s in SPECS}


def describe(spec: ParamSpec) -> str:
    """One-line description with unit and range (for ParameterDescriptor.description)."""
    if spec.choices:
        rng = "one of " + ", ".join(spec.choices)
    elif spec.lo is not None:
        rng = f"[{spec.lo:g}, {spec.hi:g}] {spec.unit}"
    else:
        rng = "any"
    return f"{spec.doc + '; ' if spec.doc else ''}unit {spec.unit}; allowed {rng}"


def default_driver_params() -> dict[str, Any]:
    """Defaults of every parameter, from the packaged driver.yaml."""
    values = load_driver_config()
    missing = set(SPEC_BY_NAME) - set(values)
    extra = set(values) - set(SPEC_BY_NAME)
    if missing or extra:
        raise ParameterError(f"driver.yaml and driver_params.SPECS disagree: missing "
                             f"{sorted(missing)}, undeclared {sorted(extra)}")
    return values


def _check_number(spec: ParamSpec, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"parameter {spec.name!r} = {value!r}: expected a finite number "
                             f"[{spec.unit}]")
    if spec.lo is not None and not spec.lo <= value <= spec.hi:
        raise ParameterError(f"parameter {spec.name!r} = {value!r} {spec.unit} is outside "
                             f"[{spec.lo:g}, {spec.hi:g}] {spec.unit}")


def validate_driver_params(values: dict[str, Any]) -> dict[str, Any]:
    """Check every value against its spec; returns the values (ints/floats normalised)."""
    out = dict(values)
    for spec in SPECS:
        if spec.name not in values:
            raise ParameterError(f"parameter {spec.name!r} is missing")
        v = values[spec.name]
        if spec.kind is str:
            if not isinstance(v, str):
                raise ParameterError(f"parameter {spec.name!r} = {v!r}: expected a string")
            if spec.choices and v not in spec.choices:
                raise ParameterError(f"parameter {spec.name!r} = {v!r}: allowed "
                                     f"{', '.join(spec.choices)}")
        elif spec.kind is list:
            if not isinstance(v, (list, tuple)) or not v:
                raise ParameterError(f"parameter {spec.name!r} = {v!r}: expected a non-empty "
                                     f"list [{spec.unit}]")
            for item in v:
                _check_number(spec, item)
            out[spec.name] = [float(x) for x in v]
        else:
            _check_number(spec, v)
            if spec.kind is int and not float(v).is_integer():
                raise ParameterError(f"parameter {spec.name!r} = {v!r}: expected an integer")
            out[spec.name] = spec.kind(v)
    if out["serial.reconnect_initial_s"] > out["serial.reconnect_max_s"]:
        raise ParameterError("parameter 'serial.reconnect_initial_s' must not exceed "
                             "'serial.reconnect_max_s'")
    if out["calibration.pump_curve_settle_s"] >= out["calibration.pump_curve_step_s"]:
        raise ParameterError("parameter 'calibration.pump_curve_settle_s' must be below "
                             "'calibration.pump_curve_step_s'")
    return out
