"""The cases of the fault matrix: what breaks, when, and on which backend.

Phases of the default dive (``default_dive``: 30 m for 60 s, 60 m for 60 s, surface), each
a trigger on the plant's true depth (vbs_sim.faults.Trigger, the same the plant's fault
schedule uses); measured on a lockstep run of the mission (descent past 15 m at ~32 s,
30 m reached ~63 s and left ~131 s, 55 m ~182 s, 60 m hold until ~265 s, 40 m on the way
up ~323 s, surfaced ~388 s):

| phase | trigger |
|---|---|
| descent | 15 m, descending |
| hold30 | 28 m descending + 30 s (mid hold) |
| hold60 | 55 m descending + 50 s (mid hold) |
| ascent | 40 m on the way up |

Kills (SIGKILL): driver, depth_controller, recorder, mission, and the whole vehicle computer
(its launcher and every node of it at once: a power loss); plant faults (the mission's
``faults:`` schedule, so they reach the plant the public way): pump failure, fill valve
stuck open, drain valve stuck closed, frozen sensor, link loss, all permanent. The issue's
split-launcher experiment: driver, depth_controller, recorder and the vehicle computer at
15 m, the vehicle computer at 50 m. HIL: the firmware in simavr, the host killed at 40 m.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from vbs_sim.faults import ASCENDING, Trigger

KILL, FAULT, SPLIT, HIL = "kill", "fault", "split", "hil"
VEHICLE = "vehicle"          # the whole vehicle-computer launcher
KILL_TARGETS = ("driver", "depth_controller", "recorder", "mission", VEHICLE)
FAULT_KINDS = ("pump_failure", "fill_valve_stuck_open", "drain_valve_stuck_closed",
               "sensor_freeze", "link_loss")
PHASES: dict[str, Trigger] = {
    "descent": Trigger(at_depth_m=15.0),
    "hold30": Trigger(at_depth_m=28.0, delay_s=30.0),
    "hold60": Trigger(at_depth_m=55.0, delay_s=50.0),
    "ascent": Trigger(at_depth_m=40.0, direction=ASCENDING),
}
OBSERVE_S = 240.0     # [s, sim] after the trigger, as the experiment
MISSION = "default_dive"


@dataclass(frozen=True)
class Case:
    """One run of the matrix."""
    group: str                    # KILL, FAULT, SPLIT or HIL
    target: str                   # a node, VEHICLE, or a fault kind
    phase: str                    # a PHASES key, or "15 m" / "50 m" / "40 m"
    trigger: Trigger
    observe_s: float = OBSERVE_S
    backend: str = "sim"          # "hil": the firmware in simavr, real time
    params: tuple[str, ...] = field(default=())   # extra -p for both launchers

    @property
    def name(self) -> str:
        return f"{self.group}-{self.target}-{self.phase}".replace(" ", "")

    @property
    def kills(self) -> bool:
        return self.group != FAULT


def kill_cases() -> list[Case]:
    return [Case(KILL, t, p, trig) for t in KILL_TARGETS for p, trig in PHASES.items()]


def fault_cases() -> list[Case]:
    return [Case(FAULT, k, p, trig) for k in FAULT_KINDS for p, trig in PHASES.items()]


def split_cases() -> list[Case]:
    """The issue's table: killed at 15 m (and the vehicle computer at 50 m) on the descent."""
    at15, at50 = Trigger(at_depth_m=15.0), Trigger(at_depth_m=50.0)
    return ([Case(SPLIT, t, "15 m", at15) for t in ("driver", "depth_controller", "recorder",
                                                    VEHICLE)]
            + [Case(SPLIT, VEHICLE, "50 m", at50)])


def hil_cases() -> list[Case]:
    return [Case(HIL, VEHICLE, "40 m", Trigger(at_depth_m=40.0), observe_s=400.0,
                 backend="hil")]


def quick_cases() -> list[Case]:
    """The subset ``make test`` runs: a respawned driver early in the dive, observed for
    about four times what the full matrix measured until the outcome (driver back under
    control +14 s). The rest is proven quicker elsewhere in the suite: the vehicle computer
    gone (the firmware alone surfacing the vehicle) on the compiled firmware with the plant
    in the loop (tests/test_firmware_autonomy.py), a killed recorder resuming into the next
    split file (tests/test_recorder_record.py)."""
    return [Case(KILL, "driver", "descent", Trigger(at_depth_m=15.0), observe_s=60.0)]


GROUPS = {KILL: kill_cases, FAULT: fault_cases, SPLIT: split_cases, HIL: hil_cases,
          "quick": quick_cases}


def select(groups: list[str], only: list[str] | None = None) -> list[Case]:
    """The cases of the named groups (KILL, FAULT, SPLIT, HIL, quick), optionally only
    those whose name contains one of ``only``."""
    unknown = sorted(set(groups) - set(GROUPS))
    if unknown:
        raise ValueError(f"unknown group(s) {', '.join(unknown)}; known: {', '.join(GROUPS)}")
    cases = [c for g in groups for c in GROUPS[g]()]
    if only:
        cases = [c for c in cases if any(o in c.name for o in only)]
    return cases


def mission_text(case: Case) -> str:
    """The case's mission file: the default dive, plus the fault as a schedule."""
    lines = ["# written by vbs_bringup.fault_matrix for one case",
             f"name: {MISSION}",
             "description: the default dive under a fault",
             "tolerance_m: 0.5",
             "leg_timeout_s: 900.0",
             "legs:",
             "  - {depth_m: 30.0, hold_s: 60.0}",
             "  - {depth_m: 60.0, hold_s: 60.0}",
             "  - {depth_m: 0.0, hold_s: 0.0}"]
    if case.group == FAULT:
        t = case.trigger
        trigger = (f"at_s: {t.at_s}" if t.at_s is not None else
                   f"at_depth_m: {t.at_depth_m}, direction: {t.direction}, delay_s: {t.delay_s}")
        lines += ["faults:", f"  - {{kind: {case.target}, {trigger}}}"]
    return "\n".join(lines) + "\n"
