"""The depth controller's respawn state: a small JSON file in the run folder.

The launcher passes its path as the node's ``state_file`` parameter (vbs_bringup's
supervision respawns a dead controller with the same parameters). The controller writes it
whenever its mode, setpoint or goal changes and every ``STATE_PERIOD_S`` otherwise (the
buoyancy bias), atomically (a temporary file renamed over it), so a SIGKILL at any instant
leaves the previous complete state. After a respawn:
- an active goal, or depth mode with a setpoint: its setpoint is resumed (the action goal
  itself died with the process: its client sees the goal aborted, and a GoalEvent ABORTED
  with "controller restarted; holding the goal's setpoint" is published for it);
- idle or emergency surface: resumed as they were;
- no file, or a file that does not parse, while the first depth reading shows the vehicle
  submerged: it holds the depth it finds (a controller must never leave a submerged
  vehicle idle, drifting with whatever ballast it has).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

STATE_VERSION = 1
STATE_PERIOD_S = 5.0     # [s] between periodic writes (the bias moves slowly)


@dataclass(frozen=True)
class LoopState:
    mode: int                         # SetMode MODE_*
    setpoint_m: float
    energy_economy: bool
    buoyancy_bias_kg: float
    t_s: float
    goal_id: str = ""                 # the active goal, if any
    goal_target_m: float = math.nan


def write_state(path: str | os.PathLike, state: LoopState) -> None:
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    data = {"version": STATE_VERSION, **asdict(state)}
    tmp.write_text(json.dumps(data, allow_nan=True))
    os.replace(tmp, p)


def read_state(path: str | os.PathLike) -> LoopState | None:
    """The saved state, or None if there is none or it cannot be read."""
    try:
        data = json.loads(Path(path).read_text())
        if data.pop("version", None) != STATE_VERSION:
            return None
        return LoopState(**data)
    except (OSError, ValueError, TypeError):
        return None
