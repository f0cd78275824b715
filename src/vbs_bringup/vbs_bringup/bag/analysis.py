"""Recorded runs as tables, mission legs and per-leg metrics (no ROS needed).

``load_run(bag)`` reads the VBS graph's topics (names from :mod:`vbs_sim.topics`, under the
run's namespace) into pandas DataFrames on one time axis ``t_s`` (header stamps where the
message has one, else the log time; seconds from the first sample of the run).
``segment_legs`` cuts the run where the commanded setpoint changes (the controller's status
``setpoint_depth_m`` while it is in depth mode, else the ``depth_setpoint`` topic) and
``leg_table`` computes each leg's metrics with :func:`vbs_control.metrics.leg_metrics`, the
same code the control benchmark uses.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from vbs_control.metrics import LegMetrics, hold_edge_rate_per_min, leg_metrics
from vbs_uno.protocol import VALVE_SETTLE_MS

from vbs_sim import topics

from .reader import Bag, open_bag

MS_PER_S = 1000.0

MODE_DEPTH = 1  # vbs_interfaces/srv/SetMode MODE_DEPTH, as reported in ControllerStatus.mode

# what each analysed series is, relative to the namespace
SERIES_TOPICS = {
    "state": topics.PLANT_STATE,          # ground truth VehicleState
    "plant_tank": topics.PLANT_TANK,      # ground truth TankState
    "tank": topics.TANK,                  # driver's TankState (flow sensor)
    "depth": topics.DEPTH,                # driver's pose, z = -depth
    "pressure": topics.PRESSURE,
    "pump": topics.PUMP_COMMAND,
    "valves": topics.VALVE_COMMAND,
    "ballast": topics.BALLAST_COMMAND,
    "status": topics.CONTROLLER_STATUS,
    "setpoint": topics.DEPTH_SETPOINT,
}


@dataclass
class Run:
    """One recorded run: its tables on a common time axis (t_s [s] from the run start)."""

    name: str
    bag_path: Path
    namespace: str
    t0_s: float
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)   # by topic name
    series: dict[str, pd.DataFrame] = field(default_factory=dict)   # by SERIES_TOPICS key

    def has(self, key: str) -> bool:
        return key in self.series and not self.series[key].empty


@dataclass(frozen=True)
class Leg:
    index: int
    t_start_s: float
    t_end_s: float
    setpoint_m: float


def _namespace_of(bag: Bag) -> str:
    """The namespace the graph ran under: the prefix of the controller/plant topics."""
    for name in bag.topics:
        for rel in (topics.CONTROLLER_STATUS, topics.PLANT_STATE, topics.DEPTH_SETPOINT):
            if name.endswith("/" + rel):
                return name[: -len(rel) - 1]
    return topics.DEFAULT_NAMESPACE


def load_run(path: str | Path, *, namespace: str | None = None, name: str | None = None,
             recover: bool = False) -> Run:
    """Read a run's bag into tables. Every topic becomes a table (``Run.tables``)."""
    with open_bag(path, recover=recover) as bag:
        ns = namespace if namespace is not None else _namespace_of(bag)
        tables = {t: bag.dataframe(t) for t in sorted(bag.topics)}
        bag_path = bag.path
    times = {}
    for topic, df in tables.items():
        if not df.empty:
            # header stamps when the publisher sets them (the first frame of a run in
            # simulated time is stamped t = 0, so a zero stamp alone does not disqualify);
            # else the recorder's receive time
            stamped = "stamp_s" in df and bool((df["stamp_s"] > 0).mean() > 0.9)
            times[topic] = df["stamp_s"] if stamped else df["t_s"]
    t0 = float(min(t.min() for t in times.values())) if times else 0.0
    for topic, t in times.items():
        tables[topic] = tables[topic].assign(t_s=t - t0)
    series = {}
    for key, rel in SERIES_TOPICS.items():
        topic = rel if rel.startswith("/") else f"{ns.rstrip('/')}/{rel}"
        if topic in tables:
            series[key] = tables[topic].sort_values("t_s", kind="stable").reset_index(drop=True)
    if "depth" in series:  # REP-103 pose: z up
        series["depth"]["depth_m"] = -series["depth"]["pose.pose.position.z"]
    run_name = name or (bag_path.parent.name if bag_path.name == "bag" else bag_path.stem
                        if bag_path.is_file() else bag_path.name)
    return Run(run_name, bag_path, ns, t0, tables, series)


def _setpoint_series(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    """(t_s, setpoint_m) with NaN where no depth goal is active."""
    if run.has("status"):
        s = run.series["status"]
        sp = s["setpoint_depth_m"].to_numpy(float).copy()
        sp[s["mode"].to_numpy() != MODE_DEPTH] = np.nan
        return s["t_s"].to_numpy(float), sp
    if run.has("setpoint"):
        s = run.series["setpoint"]
        return s["t_s"].to_numpy(float), s["data"].to_numpy(float)
    return None


def segment_legs(run: Run) -> list[Leg]:
    """Maximal intervals of one constant, active setpoint."""
    series = _setpoint_series(run)
    if series is None:
        return []
    t, sp = series
    t_end = max(float(df["t_s"].max()) for df in run.series.values() if not df.empty)
    legs: list[Leg] = []
    start = None
    for i in range(len(t)):
        changed = i == 0 or not (sp[i] == sp[i - 1] or (np.isnan(sp[i]) and np.isnan(sp[i - 1])))
        if changed:
            if start is not None and not np.isnan(sp[start]):
                legs.append(Leg(len(legs), float(t[start]), float(t[i]), float(sp[start])))
            start = i
    if start is not None and not np.isnan(sp[start]):
        legs.append(Leg(len(legs), float(t[start]), t_end, float(sp[start])))
    return [leg for leg in legs if leg.t_end_s > leg.t_start_s]


def _hold(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of a sampled signal onto times t (NaN before its first sample)."""
    idx = np.searchsorted(t_src, t, side="right") - 1
    out = np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)
    return out.astype(float)


def _merged(intervals: list[tuple[float, float]]) -> np.ndarray:
    """Overlapping or touching [start, end) intervals joined, sorted: (n, 2)."""
    out: list[list[float]] = []
    for start, end in sorted(intervals):
        if out and start <= out[-1][1]:
            out[-1][1] = max(out[-1][1], end)
        else:
            out.append([start, end])
    return np.array(out, dtype=float).reshape(-1, 2)


def valve_openings(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """(fill, drain) valve openings [start, end) [s], (n, 2) each, as the Uno drives them:
    the valve commands' plain states, plus every timed pulse for its length (a ValveCommand
    with pulse_ms, the Uno's O: that valve; a PumpCommand with pulse_ms, its U: the pump's
    direction's valve, VALVE_SETTLE_MS before and after the pump). A pulse's command and
    the idle command after it can carry one stamp: held as plain states, the pulse would
    vanish (and its two edges with it); two pulses in consecutive frames are two openings
    (sampled at the frame rate they would look like one)."""
    v = run.series["valves"]
    tv = v["t_s"].to_numpy(float)
    v_pulse = v["pulse_ms"].to_numpy(float) if "pulse_ms" in v else np.zeros(tv.size)
    pumped = run.has("pump") and "pulse_ms" in run.series["pump"]
    out = []
    for column, sign in (("fill_valve_open", 1.0), ("drain_valve_open", -1.0)):
        flag = v[column].to_numpy(float) > 0.5
        intervals, opened = [], None
        for t, is_open in zip(tv[v_pulse <= 0], flag[v_pulse <= 0], strict=True):
            if is_open and opened is None:
                opened = t
            elif not is_open and opened is not None:
                intervals.append((opened, t))
                opened = None
        if opened is not None:
            intervals.append((opened, np.inf))
        timed = (v_pulse > 0) & flag
        intervals += [(t, t + ms / MS_PER_S) for t, ms in zip(tv[timed], v_pulse[timed],
                                                              strict=True)]
        if pumped:
            pu = run.series["pump"]
            tp, ms = pu["t_s"].to_numpy(float), pu["pulse_ms"].to_numpy(float)
            timed = (ms > 0) & (pu["direction"].to_numpy(float) == sign)
            intervals += [(t, t + (m + 2 * VALVE_SETTLE_MS) / MS_PER_S)
                          for t, m in zip(tp[timed], ms[timed], strict=True)]
        out.append(_merged(intervals))
    return out[0], out[1]


def valve_signals(run: Run, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(fill, drain) valve open (1) or closed (0) at times t (``valve_openings``; an opening
    shorter than the sampling is seen at its start)."""
    return _sampled(valve_openings(run), t)


def _sampled(openings_by_valve, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for openings in openings_by_valve:
        state = np.zeros(t.size)
        for start, end in openings:
            state[(t >= start - 1e-6) & (t < max(end, start + 1e-6))] = 1.0
        out.append(state)
    return out[0], out[1]


def _valve_edges(openings: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Every opening's and closing's time [s] (an opening still open has no closing)."""
    times = np.concatenate([o.reshape(-1) for o in openings])
    return np.sort(times[np.isfinite(times)])


def _with_edges(m: LegMetrics, edges: np.ndarray, t0_s: float, t_end_s: float) -> LegMetrics:
    """The leg's valve edge counts from the edge times (leg_metrics' definitions: the
    leg's edges before its end; the hold's after its settling)."""
    before_end = edges < t_end_s
    per_min = m.hold_valve_switchings_per_min
    if m.hold_duration_s > 0.0:
        hold = int(np.sum(before_end & (edges > t0_s + m.settling_time_s)))
        per_min = hold_edge_rate_per_min(hold, m.hold_duration_s)
    return replace(m, valve_switchings=int(np.sum(before_end & (edges > t0_s))),
                   hold_valve_switchings_per_min=per_min)


def depth_signal(run: Run) -> tuple[np.ndarray, np.ndarray, str]:
    """(t_s, depth_m, source): ground truth if recorded, else the driver's depth."""
    for key, column in (("state", "depth_m"), ("depth", "depth_m"),
                        ("status", "estimated_depth_m")):
        if run.has(key):
            df = run.series[key]
            return df["t_s"].to_numpy(float), df[column].to_numpy(float), f"{key}.{column}"
    raise ValueError(f"run {run.name}: no depth in the bag (expected {topics.PLANT_STATE}, "
                     f"{topics.DEPTH} or {topics.CONTROLLER_STATUS} under {run.namespace})")


def leg_table(run: Run, *, tolerance_m: float | None = None) -> pd.DataFrame:
    """One row per leg: the leg and its LegMetrics (vbs_control.metrics.leg_metrics)."""
    t, z, source = depth_signal(run)
    openings = valve_openings(run) if run.has("valves") else None
    edges = None if openings is None else _valve_edges(openings)
    rows = []
    for leg in segment_legs(run):
        sel = (t >= leg.t_start_s) & (t <= leg.t_end_s)
        if sel.sum() < 2:
            continue
        tl = t[sel]
        kwargs = {}
        if run.has("state"):
            st = run.series["state"]
            kwargs["pump_power_w"] = _hold(st["t_s"].to_numpy(float),
                                           st["pump_power_w"].to_numpy(float), tl)
        if openings is not None:
            kwargs["fill_valve"], kwargs["drain_valve"] = _sampled(openings, tl)
        tank_key = "plant_tank" if run.has("plant_tank") else "tank" if run.has("tank") else None
        if tank_key:
            tk = run.series[tank_key]
            kwargs["tank_pressure_pa"] = _hold(tk["t_s"].to_numpy(float),
                                               tk["air_pressure_pa"].to_numpy(float), tl)
        if tolerance_m is not None:
            kwargs["tolerance_m"] = tolerance_m
        # a leg is one constant setpoint by construction (segment_legs); its last sample
        # can already carry the next leg's setpoint, so pass the leg's own value, and its
        # end (the next goal's start: the first command of that goal is not this hold's)
        m = leg_metrics(tl, z[sel], leg.setpoint_m, t_end_s=leg.t_end_s, **kwargs)
        if edges is not None:          # from the openings themselves, not their samples
            m = _with_edges(m, edges, float(tl[0]), leg.t_end_s)
        rows.append({"run": run.name, "leg": leg.index, "setpoint_m": leg.setpoint_m,
                     "t_end_s": leg.t_end_s, "depth_source": source, **m.as_dict()})
    return pd.DataFrame(rows)


def export_tables(run: Run, out_dir: str | Path, *, csv: bool = True,
                  parquet: bool = False) -> list[Path]:
    """Every topic's table as CSV and/or Parquet (file names from the topic names)."""
    out = Path(out_dir) / "tables"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for topic, df in run.tables.items():
        stem = topic.strip("/").replace("/", "__") or "root"
        flat = df.copy()
        for col in flat.columns:  # arrays and nested sequences as text
            if flat[col].dtype == object and len(flat) and not isinstance(flat[col].iloc[0], str):
                flat[col] = flat[col].map(lambda v: repr(v.tolist() if hasattr(v, "tolist")
                                                         else v))
        if csv:
            written.append(out / f"{stem}.csv")
            flat.to_csv(written[-1], index=False)
        if parquet:
            written.append(out / f"{stem}.parquet")
            flat.to_parquet(written[-1], index=False)
    return written
