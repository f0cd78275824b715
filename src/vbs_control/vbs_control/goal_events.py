"""A GoToDepth goal as plain data: the request, its events (the GoalEvent message on
``controller/goals``) and its result (the action's result), with the codes of the messages.
No ROS: the node copies these into vbs_interfaces messages field by field."""
from __future__ import annotations

import math
from dataclasses import dataclass

from .goal_tracker import GoalTracker
from .leg_energy import LegEnergy

# vbs_interfaces/msg/GoalEvent EVENT_*
EVENT_ACCEPTED = 0
EVENT_ARRIVED = 1          # first time within tolerance
EVENT_SUCCEEDED = 2
EVENT_ABORTED = 3          # timed out, or refused while running (emergency surface)
EVENT_CANCELED = 4         # the vehicle brakes and holds where it comes to rest
EVENT_PREEMPTED = 5        # a newer goal (or a depth_setpoint) took over
EVENT_NAMES = {EVENT_ACCEPTED: "accepted", EVENT_ARRIVED: "arrived",
               EVENT_SUCCEEDED: "succeeded", EVENT_ABORTED: "aborted",
               EVENT_CANCELED: "canceled", EVENT_PREEMPTED: "preempted"}
TERMINAL_EVENTS = (EVENT_SUCCEEDED, EVENT_ABORTED, EVENT_CANCELED, EVENT_PREEMPTED)

# vbs_interfaces/action/GoToDepth goal ENERGY_MODE_*
ENERGY_MODE_DEFAULT = 0    # the controller's energy_mode parameter
ENERGY_MODE_FAST = 1
ENERGY_MODE_ECONOMY = 2
ENERGY_MODE_NAMES = {ENERGY_MODE_FAST: "fast", ENERGY_MODE_ECONOMY: "economy"}


def rejection(spec: GoalSpec, rated_depth_m: float) -> str:
    """'' if a goal's own fields can be accepted (target within [0, rated], a known energy
    mode), else why not."""
    if math.isnan(spec.target_depth_m) or not 0.0 <= spec.target_depth_m <= rated_depth_m:
        return f"goal {spec.target_depth_m} m rejected: outside [0, {rated_depth_m}] m"
    if spec.energy_mode not in (ENERGY_MODE_DEFAULT, ENERGY_MODE_FAST, ENERGY_MODE_ECONOMY):
        return f"goal rejected: unknown energy_mode {spec.energy_mode}"
    return ""


@dataclass(frozen=True)
class GoalSpec:
    """What a GoToDepth goal asks (0 = the controller's default, as in the action)."""

    target_depth_m: float
    hold_time_s: float = 0.0
    tolerance_m: float = 0.0
    timeout_s: float = 0.0
    energy_mode: int = ENERGY_MODE_DEFAULT


@dataclass(frozen=True)
class GoalEvent:
    """One event of a goal's life (vbs_interfaces/msg/GoalEvent)."""

    goal_id: str
    event: int
    t_s: float                   # when (the controller's clock) [s]
    target_depth_m: float        # the depth held (the request clipped to the setpoint limits)
    tolerance_m: float
    hold_time_s: float
    energy_mode: int             # ENERGY_MODE_FAST or _ECONOMY in force
    start_t_s: float
    arrival_t_s: float           # NaN until arrived
    start_depth_m: float
    depth_m: float
    overshoot_m: float
    pump_energy_j: float
    energy_eq19_j: float
    energy_eq20_j: float
    message: str

    @property
    def name(self) -> str:
        return EVENT_NAMES[self.event]


@dataclass(frozen=True)
class GoalResult:
    """A finished goal (vbs_interfaces/action/GoToDepth result)."""

    goal_id: str
    outcome: int                 # the terminal EVENT_*
    success: bool
    message: str
    final_depth_m: float
    final_error_m: float
    arrival_time_s: float        # since the goal started; NaN if never
    elapsed_s: float
    overshoot_m: float
    pump_energy_j: float
    start_t_s: float
    arrival_t_s: float           # NaN if never
    start_depth_m: float
    energy_eq19_j: float
    energy_eq20_j: float

    @property
    def arrived(self) -> bool:
        return not math.isnan(self.arrival_t_s)


@dataclass
class ActiveGoal:
    """The goal the controller is executing (depth_loop.DepthLoop.goal)."""

    goal_id: str
    spec: GoalSpec
    target_m: float                  # clipped to the setpoint limits
    tolerance_m: float
    energy_mode: int
    tracker: GoalTracker
    start_energy_j: float
    note: str = ""                   # e.g. "target clipped to ..."
    peak_buoyancy_kg: float = 0.0    # largest net buoyancy in the travel direction [kg]
    arrived_sent: bool = False


def leg_energies(g: ActiveGoal, energy: LegEnergy) -> tuple[float, float]:
    """(eq. 19 with the real pump curve, eq. 20) of the goal so far [J] (leg_energy)."""
    tr = g.tracker
    distance = abs(g.target_m - tr.start_depth_m)
    e19 = energy.eq19_pump_j(tr.start_depth_m, g.target_m, g.peak_buoyancy_kg)
    arrival = tr.arrival_time_s if not math.isnan(tr.arrival_time_s) else tr.elapsed_s
    speed = distance / arrival if arrival > 0.0 else math.nan
    return e19, energy.eq20_j(distance, speed)


def event_of(g: ActiveGoal, event: int, t_s: float, message: str,
             energy: LegEnergy) -> GoalEvent:
    tr = g.tracker
    e19, e20 = leg_energies(g, energy)
    return GoalEvent(g.goal_id, event, t_s, g.target_m, g.tolerance_m, g.spec.hold_time_s,
                     g.energy_mode, tr.start_t_s, tr.start_t_s + tr.arrival_time_s,
                     tr.start_depth_m, tr.depth_m, tr.overshoot_m, tr.energy_j, e19, e20,
                     message)


def result_of(g: ActiveGoal, event: int, message: str, energy: LegEnergy) -> GoalResult:
    tr = g.tracker
    e19, e20 = leg_energies(g, energy)
    return GoalResult(g.goal_id, event, event == EVENT_SUCCEEDED, message, tr.depth_m,
                      tr.error_m, tr.arrival_time_s, tr.elapsed_s, tr.overshoot_m, tr.energy_j,
                      tr.start_t_s, tr.start_t_s + tr.arrival_time_s, tr.start_depth_m, e19,
                      e20)
