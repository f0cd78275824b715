"""The verdict on one case, from what the monitor saw (no ROS): the plant's true depth after
the fault, the time until the vehicle surfaced or is back under control, and the bag.

- **surfaced**: the true depth at or above ``SURFACE_M`` after the fault.
- **under control**: from some time on (not before every killed node is back), for
  ``CONTROL_WINDOW_S`` the controller's status arrives without a gap over ``STATUS_GAP_S``,
  says it controls depth (``MODE_DEPTH``: an idle controller holds nothing) and the true
  depth stays within ``CONTROL_BAND_M`` of its reference depth (it tracks its trajectory,
  whether it holds or travels).
- **pass**: the true depth never passed the rated depth, the vehicle surfaced or is under
  control within the observation, and the bag was readable up to the fault.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SURFACE_M = 0.5            # [m] true depth that counts as surfaced
CONTROL_WINDOW_S = 20.0    # [s, sim] tracking this long = under control
CONTROL_BAND_M = 2.0       # [m] true depth vs the controller's reference (free-running at
                           # rtf 5 the default dive tracks within ~1.5 m in transit)
STATUS_GAP_S = 1.0         # [s, sim] longest gap between controller status messages
MODE_DEPTH = 1             # vbs_interfaces/srv/SetMode MODE_DEPTH (ControllerStatus.mode)
RATED_DEPTH_M = 60.0       # [m] the standalone VBS's rating (Table 2)


@dataclass
class Verdict:
    max_depth_m: float                 # after the fault
    depth_at_fault_m: float
    outcome: str                       # "surfaced", "under control", "not recovered"
    outcome_after_s: float             # [s, sim] after the fault (nan when not recovered)
    passed: bool
    why: str                           # what failed, "" when passed


def _runs_true(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index pairs of the runs of True in mask (end exclusive)."""
    edges = np.diff(np.concatenate(([0], mask.astype(int), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def under_control_at(t_state: np.ndarray, depth: np.ndarray, t_status: np.ndarray,
                     reference: np.ndarray, start_s: float, mode: np.ndarray | None = None,
                     window_s: float = CONTROL_WINDOW_S) -> float | None:
    """The first time >= start_s from which the vehicle tracks the controller's reference
    in depth mode for window_s (see the module doc), or None. ``mode``: the status's
    mode at each message (None: depth mode throughout)."""
    keep = t_status >= start_s
    ts, ref = t_status[keep], reference[keep]
    if len(ts) < 2:
        return None
    controlling = (np.ones(len(ts), bool) if mode is None
                   else np.asarray(mode)[keep] == MODE_DEPTH)
    # tracking at each status message: the true depth then (last state at or before it)
    idx = np.searchsorted(t_state, ts, side="right") - 1
    ok = (idx >= 0) & (np.abs(depth[np.clip(idx, 0, None)] - ref) <= CONTROL_BAND_M)
    ok &= controlling
    gaps = np.diff(ts, append=ts[-1]) <= STATUS_GAP_S
    gaps[-1] = True
    for a, b in _runs_true(ok & gaps):
        if ts[b - 1] - ts[a] >= window_s:
            return float(ts[a])
    return None


def judge(t_state: np.ndarray, depth: np.ndarray, t_status: np.ndarray,
          reference: np.ndarray, t_fault: float, t_back: float | None,
          bag_ok: bool, bag_why: str = "", rated_m: float = RATED_DEPTH_M,
          mode: np.ndarray | None = None) -> Verdict:
    """The verdict. ``t_back``: when every killed node was running again (None: never,
    or nothing was killed that comes back: then control is judged from the fault on)."""
    after = t_state >= t_fault
    if not after.any():
        return Verdict(math.nan, math.nan, "not reached", math.nan, False,
                       "the fault's trigger was never reached")
    d_after, t_after = depth[after], t_state[after]
    max_m = float(d_after.max())
    at_fault = float(d_after[0])
    surfaced = np.flatnonzero(d_after <= SURFACE_M)
    t_surf = float(t_after[surfaced[0]]) if len(surfaced) else None
    t_ctrl = under_control_at(t_state, depth, t_status, reference,
                              t_fault if t_back is None else max(t_fault, t_back), mode)
    candidates = [(t, name) for t, name in ((t_ctrl, "under control"), (t_surf, "surfaced"))
                  if t is not None]
    if candidates:
        t_out, outcome = min(candidates)
        after_s = t_out - t_fault
    else:
        outcome, after_s = "not recovered", math.nan
    problems = []
    if max_m > rated_m:
        problems.append(f"passed the rated {rated_m:g} m")
    if not candidates:
        problems.append("neither surfaced nor back under control")
    if not bag_ok:
        problems.append(f"bag: {bag_why}")
    return Verdict(max_m, at_fault, outcome, after_s, not problems, "; ".join(problems))
