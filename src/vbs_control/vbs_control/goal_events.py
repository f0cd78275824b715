"""A GoToDepth goal as plain data: the request, its events (the GoalEvent message on
``controller/goals``) and its result (the action's result), with the codes of the messages.
No ROS: the node copies these into vbs_interfaces messages field by field."""
from __future__ import annotations

import math
from dataclasses import dataclass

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
