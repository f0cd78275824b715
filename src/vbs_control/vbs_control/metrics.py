"""Per-leg performance metrics of a depth-control run.

One function, `leg_metrics`, shared by the control benchmark (simulated runs) and the bag
analysis (recorded runs). It takes plain numpy arrays, tolerates NaNs (dropped sample by
sample, per signal) and irregular, unsorted sampling (everything is time-weighted with the
trapezoid rule, never averaged per sample).

Definitions (depth z positive down [m], error e = z - z_target):
- arrival time: first time, from the leg start, at which |e| <= tolerance_m.
- overshoot: largest excursion past the target in the direction of travel [m] (>= 0); for a
  leg that starts inside the tolerance band (a pure hold) it is the largest |e|.
- settling time: time from the leg start after which |e| stays <= tolerance_m to the end of
  the leg (NaN if the last sample is outside the band).
- hold window: from the settling time to the end of the leg; hold RMS is the time-weighted
  RMS of e over it, switchings per minute are counted in it (NaN for a hold shorter than
  ``MIN_RATE_WINDOW_S``: a mission that ends on arrival holds for a few seconds, and 7 edges
  in 4 s are no rate of 100 a minute). The leg ends when the next
  goal starts (``t_end_s``): a sample stamped then already carries the next goal's first
  command, so samples after it are dropped and an edge at it or later is the next leg's
  (without ``t_end_s`` the leg ends at its last sample, edges there included).
- landing: the first rest in the hold window, where the vehicle's progress in the direction
  of travel (towards the target, and past it on an overshoot) ends: the furthest point
  before it has come back by more than ``REST_MARGIN_M`` (depth noise of a few mm is no
  rest: with a bag's plant truth it is exact, with a real vehicle's depth approximate);
  ``hold_approach_rms_m`` is the hold window's RMS with e zeroed from the landing on (what
  the approach's last ``tolerance_m`` alone puts into hold RMS), ``hold_rest_rms_m`` the
  RMS from the landing to the end, ``landing_error_m`` e there.
- pump energy: integral of the pump electrical power [J].
- valve switchings: number of state changes of the fill and drain valves (each edge counts).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

_SECONDS_PER_MINUTE = 60.0
MIN_RATE_WINDOW_S = 10.0   # [s] the shortest hold given valve edges a minute (module doc)
REST_MARGIN_M = 0.02       # [m] a landing is a turn back by more than this (module doc)


@dataclass(frozen=True)
class LegMetrics:
    """Metrics of one leg (one constant setpoint). Times are relative to the leg start [s]."""

    t_start_s: float
    duration_s: float
    start_depth_m: float
    target_depth_m: float
    arrival_time_s: float          # NaN if the band was never reached
    overshoot_m: float
    settling_time_s: float         # NaN if not settled at the end of the leg
    hold_rms_m: float              # NaN if not settled
    hold_max_abs_m: float
    hold_duration_s: float
    final_error_m: float
    pump_energy_j: float           # NaN if no pump power was given
    valve_switchings: int          # -1 if no valve signal was given
    hold_valve_switchings_per_min: float
    max_tank_pressure_pa: float    # NaN if no tank pressure was given
    tolerance_m: float
    landing_error_m: float = float("nan")       # e at the landing (module doc)
    hold_approach_rms_m: float = float("nan")   # the approach's share of hold RMS
    hold_rest_rms_m: float = float("nan")       # RMS from the landing on

    def as_dict(self) -> dict:
        return asdict(self)


def _as_1d(name: str, values, n: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size != n:
        raise ValueError(f"leg_metrics: '{name}' has {arr.size} samples, t_s has {n}")
    return arr


def _time_weighted_rms(t: np.ndarray, e: np.ndarray) -> float:
    if t.size == 0:
        return float("nan")
    if t.size == 1 or t[-1] <= t[0]:
        return float(np.sqrt(np.mean(e**2)))
    return float(np.sqrt(np.trapezoid(e**2, t) / (t[-1] - t[0])))


def _count_edges(t: np.ndarray, state: np.ndarray) -> tuple[int, np.ndarray]:
    """Number of state changes of a boolean-like signal, and the times of the changes."""
    ok = np.isfinite(state)
    s = state[ok] > 0.5
    ts = t[ok]
    if s.size < 2:
        return 0, np.empty(0)
    edges = np.flatnonzero(s[1:] != s[:-1]) + 1
    return int(edges.size), ts[edges]


def leg_metrics(t_s, depth_m, setpoint_m, *, pump_power_w=None, fill_valve=None,
                drain_valve=None, tank_pressure_pa=None, tolerance_m: float = 0.5,
                t_end_s: float | None = None) -> LegMetrics:
    """Metrics of one leg from sampled signals (all arrays of the same length as t_s).

    setpoint_m may be a scalar or an array; the leg target is its last finite value.
    t_end_s: when the next goal started [s] (module doc), None: the leg's last sample.
    """
    if not tolerance_m > 0.0:
        raise ValueError(f"leg_metrics: tolerance_m must be > 0 m, got {tolerance_m}")
    t_all = np.asarray(t_s, dtype=float).reshape(-1)
    n = t_all.size
    z_all = _as_1d("depth_m", depth_m, n)
    sp = np.asarray(setpoint_m, dtype=float).reshape(-1)
    sp = np.full(n, sp[0]) if sp.size == 1 else _as_1d("setpoint_m", sp, n)
    signals = {"pump_power_w": pump_power_w, "fill_valve": fill_valve,
               "drain_valve": drain_valve, "tank_pressure_pa": tank_pressure_pa}
    signals = {k: None if v is None else _as_1d(k, v, n) for k, v in signals.items()}
    if t_end_s is not None:
        keep = ~(t_all > t_end_s)            # NaN stamps stay (dropped below as before)
        t_all, z_all, sp = t_all[keep], z_all[keep], sp[keep]
        signals = {k: None if v is None else v[keep] for k, v in signals.items()}
        n = t_all.size
    pump_power_w, fill_valve, drain_valve, tank_pressure_pa = signals.values()
    edge_end = np.inf if t_end_s is None else float(t_end_s)
    finite_sp = sp[np.isfinite(sp)]
    if finite_sp.size == 0:
        raise ValueError("leg_metrics: 'setpoint_m' has no finite value")
    target = float(finite_sp[-1])

    order = np.argsort(t_all, kind="stable")
    t_all, z_all, sp = t_all[order], z_all[order], sp[order]
    ok = np.isfinite(t_all) & np.isfinite(z_all)
    t, z = t_all[ok], z_all[ok]
    if t.size == 0:
        raise ValueError("leg_metrics: no sample with finite t_s and depth_m")
    t0 = float(t[0])
    e = z - target
    inside = np.abs(e) <= tolerance_m

    arrival = float(t[np.argmax(inside)] - t0) if inside.any() else float("nan")

    start_depth = float(z[0])
    direction = np.sign(target - start_depth) if abs(target - start_depth) > tolerance_m else 0.0
    if direction == 0.0:
        overshoot = float(np.max(np.abs(e)))
    else:
        overshoot = float(max(0.0, np.max(direction * e)))

    if inside[-1]:
        outside_idx = np.flatnonzero(~inside)
        settle_idx = 0 if outside_idx.size == 0 else int(outside_idx[-1]) + 1
        settling = float(t[settle_idx] - t0)
        t_hold, e_hold = t[settle_idx:], e[settle_idx:]
        hold_rms = _time_weighted_rms(t_hold, e_hold)
        hold_max = float(np.max(np.abs(e_hold)))
        hold_start = float(t[settle_idx])
        hold_duration = float(t[-1] - hold_start)
        landing = _landing_index(e_hold)
        landing_error = float(e_hold[landing])
        hold_approach = _time_weighted_rms(
            t_hold, np.where(np.arange(e_hold.size) < landing, e_hold, 0.0))
        hold_rest = _time_weighted_rms(t_hold[landing:], e_hold[landing:])
    else:
        settling = hold_rms = hold_max = float("nan")
        landing_error = hold_approach = hold_rest = float("nan")
        hold_start, hold_duration = float("inf"), 0.0

    pump_energy = float("nan")
    if pump_power_w is not None:
        p = _as_1d("pump_power_w", pump_power_w, n)[order]
        okp = np.isfinite(p) & np.isfinite(t_all)
        pump_energy = float(np.trapezoid(p[okp], t_all[okp])) if okp.sum() >= 2 else 0.0

    switchings = -1
    per_min = float("nan")
    if fill_valve is not None or drain_valve is not None:
        switchings = 0
        hold_edges = 0
        for name, sig in (("fill_valve", fill_valve), ("drain_valve", drain_valve)):
            if sig is None:
                continue
            s = _as_1d(name, sig, n)[order]
            okt = np.isfinite(t_all)
            count, times = _count_edges(t_all[okt], s[okt])
            switchings += count
            hold_edges += int(np.sum((times > hold_start) & (times < edge_end)))
        per_min = hold_edge_rate_per_min(hold_edges, hold_duration)

    max_tank = float("nan")
    if tank_pressure_pa is not None:
        pt = _as_1d("tank_pressure_pa", tank_pressure_pa, n)
        if np.isfinite(pt).any():
            max_tank = float(np.nanmax(pt))

    return LegMetrics(
        t_start_s=t0, duration_s=float(t[-1] - t0), start_depth_m=start_depth,
        target_depth_m=target, arrival_time_s=arrival, overshoot_m=overshoot,
        settling_time_s=settling, hold_rms_m=hold_rms, hold_max_abs_m=hold_max,
        hold_duration_s=hold_duration, final_error_m=float(e[-1]),
        pump_energy_j=pump_energy, valve_switchings=switchings,
        hold_valve_switchings_per_min=per_min, max_tank_pressure_pa=max_tank,
        tolerance_m=float(tolerance_m), landing_error_m=landing_error,
        hold_approach_rms_m=hold_approach, hold_rest_rms_m=hold_rest,
    )


def hold_edge_rate_per_min(edges: int, hold_duration_s: float) -> float:
    """Valve edges a minute in a hold of ``hold_duration_s`` (NaN below MIN_RATE_WINDOW_S:
    module doc)."""
    if not hold_duration_s >= MIN_RATE_WINDOW_S:
        return float("nan")
    return edges / (hold_duration_s / _SECONDS_PER_MINUTE)


def _landing_index(e_hold: np.ndarray) -> int:
    """The hold window's landing sample (module doc)."""
    progress = (-1.0 if e_hold[0] > 0.0 else 1.0) * e_hold
    back = np.flatnonzero(np.maximum.accumulate(progress) - progress > REST_MARGIN_M)
    upto = progress[:back[0]] if back.size else progress
    return int(np.argmax(upto))
