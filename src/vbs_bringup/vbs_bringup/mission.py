"""Missions: a named sequence of depth goals with hold times, loaded from a small YAML file.

Every key is a ``vbs_sim.parameters.ParamSpec`` (unit, range, default): a bad file is refused
in one line naming the file, the leg, the key and what is allowed (``MissionError``), and
unknown keys are refused with the known ones. The launcher loads the mission before it
starts anything; the mission node loads it again when it starts.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from vbs_sim.parameters import REQUIRED, ParameterError, ParamSpec, validate

MISSIONS_DIR = Path(__file__).parent / "missions"
RATED_DEPTH_M = 60.0   # [m] the standalone VBS's rated depth (Table 2): the deepest leg


class MissionError(ParameterError):
    """A mission file that cannot be run; the message names the file and the field."""


def leg_specs(rated_depth_m: float = RATED_DEPTH_M) -> tuple[ParamSpec, ...]:
    return (ParamSpec("depth_m", REQUIRED, "m", 0.0, rated_depth_m, kind="double",
                      doc="goal depth, + down; 0 = surface"),
            ParamSpec("hold_s", REQUIRED, "s", 0.0, 86400.0, kind="double",
                      doc="hold time within tolerance once arrived"))


MISSION_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("name", "", doc="mission name; '' = the file's name"),
    ParamSpec("description", ""),
    ParamSpec("tolerance_m", 0.5, "m", 0.01, 10.0, doc="arrival band around each goal depth"),
    ParamSpec("leg_timeout_s", 900.0, "s", 1.0, 1e6, doc="time allowed per leg"),
)
LEGS_KEY = "legs"


@dataclass(frozen=True)
class Leg:
    depth_m: float   # [m] goal depth, + down; 0 = surface
    hold_s: float    # [s] hold time within tolerance once arrived


@dataclass(frozen=True)
class Mission:
    name: str
    description: str
    legs: tuple[Leg, ...]
    tolerance_m: float
    leg_timeout_s: float

    @property
    def planned_hold_s(self) -> float:
        return sum(leg.hold_s for leg in self.legs)


def mission_path(path_or_name: str | Path) -> Path:
    """A mission file by path, or by the name of a bundled mission (``default_dive``)."""
    path = Path(path_or_name)
    if not path.exists():
        path = MISSIONS_DIR / f"{path_or_name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in MISSIONS_DIR.glob("*.yaml"))
        raise MissionError(f"mission {path_or_name!r} not found (bundled: {', '.join(known)})")
    return path


def load_mission(path_or_name: str | Path, rated_depth_m: float = RATED_DEPTH_M) -> Mission:
    """Load and check a mission (MissionError, one line, on anything wrong)."""
    path = mission_path(path_or_name)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise MissionError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise MissionError(f"{path}: expected a mapping of mission keys")
    raw_legs = data.get(LEGS_KEY)
    if not isinstance(raw_legs, list) or not raw_legs:
        raise MissionError(f"{path}: 'legs' must be a non-empty list of {{depth_m, hold_s}}")
    top = {k: _text(v) if k in ("name", "description") else v
           for k, v in data.items() if k != LEGS_KEY}
    values = _checked(path, "mission", MISSION_SPECS, top)
    specs = leg_specs(rated_depth_m)
    legs = []
    for i, leg in enumerate(raw_legs):
        if not isinstance(leg, dict):
            raise MissionError(f"{path}: leg {i + 1}: expected a mapping {{depth_m, hold_s}}")
        legs.append(Leg(**_checked(path, f"leg {i + 1}", specs, leg)))
    return Mission(name=values["name"] or path.stem, description=values["description"],
                   legs=tuple(legs), tolerance_m=values["tolerance_m"],
                   leg_timeout_s=values["leg_timeout_s"])


def _text(value: Any) -> Any:
    return value if value is None else str(value)


def _checked(path: Path, context: str, specs: tuple[ParamSpec, ...],
             values: dict[str, Any]) -> dict[str, Any]:
    try:
        return validate(specs, values)
    except ParameterError as exc:
        raise MissionError(f"{path}: {context}: {exc}") from None
