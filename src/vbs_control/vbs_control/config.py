"""The controller's configuration: the shared ``ControllerConfig`` and its file.

``vbs_control/config/controller.yaml`` holds every parameter (units, defaults, ranges) for
the node and the library alike: ``load_controller_config()`` reads it flat (dotted names),
``build_config(values)`` splits such a flat set into the ``ControllerConfig`` shared by all
strategies (with its ``reference.*`` and ``hold.*`` sections) and the strategy's own values.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from importlib import resources
from typing import Any

import yaml

from .hold import HoldConfig
from .reference import ReferenceConfig

CONFIG_FILE = "controller.yaml"


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters shared by all strategies (units in the names; ranges in controller.yaml)."""

    period_s: float = 0.1                 # nominal control period (first step) [s]
    linear_distance_m: float = 1.0        # depth error that saturates the pump [m]
    min_depth_m: float = 0.0              # shallowest setpoint [m]
    floor_depth_m: float = 0.0            # sea floor [m]; 0 = none
    floor_margin_m: float = 2.0           # deepest setpoint above the floor [m]
    on_fraction: float = 0.6              # pump on above this fraction of the 9 V flow [-]
    off_fraction: float = 0.3             # pump off below it [-]
    min_dwell_s: float = 1.0              # minimum off time before a small pulse [s]
    resync_error_m: float = 3.0           # reference re-synced when tracking error exceeds [m]
    hold_band_m: float = 0.5              # phase "hold" when the reference is this close [m]
    tank_margin_kg: float = 0.05          # stay this far from the tank limits [kg]
    fill_margin_counts: float = 0.0       # no fill request this many depth counts above rated [-]
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    hold: HoldConfig = field(default_factory=HoldConfig)


def load_controller_config(path: str | None = None) -> dict[str, Any]:
    """The ``vbs_control/config/controller.yaml`` parameters (node and library share it)."""
    if path is None:
        text = resources.files("vbs_control").joinpath("config", CONFIG_FILE).read_text()
    else:
        with open(path) as fh:
            text = fh.read()
    doc = yaml.safe_load(text)
    try:
        return dict(doc["depth_controller"]["ros__parameters"])
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{CONFIG_FILE}: no depth_controller.ros__parameters section") from exc


def _split_config(cls, values: dict[str, Any]) -> tuple[dict, dict]:
    names = {f.name for f in fields(cls)}
    mine = {k: v for k, v in values.items() if k in names}
    rest = {k: v for k, v in values.items() if k not in names}
    return mine, rest


def build_config(values: dict[str, Any]) -> tuple[ControllerConfig, dict[str, Any]]:
    """Split flat parameters (``reference.x`` / ``hold.x`` dotted) into the shared
    ControllerConfig and the strategy's own parameters."""
    sections = {}
    for prefix, cls in (("reference", ReferenceConfig), ("hold", HoldConfig)):
        sub = {k.split(".", 1)[1]: v for k, v in values.items()
               if k.startswith(prefix + ".")}
        unknown = set(sub) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"controller: unknown {prefix} parameter(s) {sorted(unknown)}")
        sections[prefix] = cls(**sub)
    flat = {k: v for k, v in values.items() if "." not in k}
    mine, rest = _split_config(ControllerConfig, flat)
    return ControllerConfig(**sections, **mine), rest
