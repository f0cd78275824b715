"""Missions: a named sequence of depth goals with hold times, loaded from a small YAML file."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

MISSIONS_DIR = Path(__file__).parent / "missions"


class MissionError(ValueError):
    """A mission file that cannot be run; the message names the file and the field."""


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


def load_mission(path_or_name: str | Path, rated_depth_m: float = 60.0) -> Mission:
    """Load a mission by file path or by the name of a bundled mission (``default_dive``)."""
    path = Path(path_or_name)
    if not path.exists():
        path = MISSIONS_DIR / f"{path_or_name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in MISSIONS_DIR.glob("*.yaml"))
        raise MissionError(f"mission {path_or_name!r} not found (bundled: {', '.join(known)})")
    data = yaml.safe_load(path.read_text()) or {}

    def number(where: dict, key: str, low: float, high: float, context: str) -> float:
        if key not in where:
            raise MissionError(f"{path}: {context}: missing '{key}'")
        try:
            value = float(where[key])
        except (TypeError, ValueError):
            raise MissionError(f"{path}: {context}: '{key}' must be a number") from None
        if not low <= value <= high:
            raise MissionError(f"{path}: {context}: '{key}' = {value} outside [{low}, {high}]")
        return value

    raw_legs = data.get("legs")
    if not isinstance(raw_legs, list) or not raw_legs:
        raise MissionError(f"{path}: 'legs' must be a non-empty list of {{depth_m, hold_s}}")
    legs = tuple(
        Leg(depth_m=number(leg, "depth_m", 0.0, rated_depth_m, f"leg {i + 1}"),
            hold_s=number(leg, "hold_s", 0.0, 86400.0, f"leg {i + 1}"))
        for i, leg in enumerate(raw_legs)
    )
    return Mission(
        name=str(data.get("name", path.stem)),
        description=str(data.get("description", "")),
        legs=legs,
        tolerance_m=number({"tolerance_m": 0.5, **data}, "tolerance_m", 0.01, 10.0, "mission"),
        leg_timeout_s=number({"leg_timeout_s": 900.0, **data}, "leg_timeout_s", 1.0, 1e6,
                             "mission"),
    )
