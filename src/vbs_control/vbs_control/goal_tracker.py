"""Live bookkeeping of one GoToDepth goal: phase (travel / settle / hold), arrival time,
overshoot, hold time and the pump energy spent, updated sample by sample.

The post-run numbers come from vbs_control.metrics on the recorded bag; this tracker is what
the action server needs while the goal runs (no ROS in here)."""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class GoalOutcome:
    done: bool
    success: bool
    message: str


class GoalTracker:
    """Follows one goal from its start sample until it succeeds or times out.

    The goal succeeds after ``hold_time_s`` spent continuously within ``tolerance_m`` of
    the target after the first arrival (leaving the band restarts the hold count).
    """

    def __init__(self, target_depth_m: float, tolerance_m: float, hold_time_s: float,
                 timeout_s: float, start_t_s: float, start_depth_m: float,
                 start_energy_j: float = 0.0):
        self.target_depth_m = target_depth_m
        self.tolerance_m = tolerance_m
        self.hold_time_s = hold_time_s
        self.timeout_s = timeout_s
        self.start_t_s = start_t_s
        self.start_energy_j = start_energy_j
        self.start_depth_m = start_depth_m
        self.direction = 1.0 if target_depth_m >= start_depth_m else -1.0  # + = descending
        self.arrival_time_s = math.nan      # since goal start
        self.overshoot_m = 0.0
        self.depth_m = start_depth_m
        self.elapsed_s = 0.0
        self.energy_j = 0.0
        self._band_entered_s: float | None = None

    @property
    def error_m(self) -> float:
        return self.depth_m - self.target_depth_m

    @property
    def phase(self) -> str:
        if math.isnan(self.arrival_time_s):
            return "travel"
        return "hold" if self._band_entered_s is not None else "settle"

    def update(self, t_s: float, depth_m: float, energy_j: float | None = None) -> GoalOutcome:
        self.depth_m = depth_m
        self.elapsed_s = t_s - self.start_t_s
        if energy_j is not None:
            self.energy_j = energy_j - self.start_energy_j
        past = self.direction * (depth_m - self.target_depth_m)
        if not math.isnan(self.arrival_time_s) or past >= 0.0:
            self.overshoot_m = max(self.overshoot_m, past)
        inside = abs(self.error_m) <= self.tolerance_m
        if inside:
            if math.isnan(self.arrival_time_s):
                self.arrival_time_s = self.elapsed_s
            if self._band_entered_s is None:
                self._band_entered_s = t_s
            if t_s - self._band_entered_s >= self.hold_time_s:
                return GoalOutcome(True, True, f"held {self.target_depth_m:.2f} m "
                                   f"for {self.hold_time_s:.1f} s")
        else:
            self._band_entered_s = None
        if self.elapsed_s > self.timeout_s:
            return GoalOutcome(True, False, f"timed out after {self.timeout_s:.0f} s at "
                               f"{depth_m:.2f} m (target {self.target_depth_m:.2f} m)")
        return GoalOutcome(False, False, "")
