"""Seeded Monte Carlo of the depth controller used the way other stacks drive it (issue 11).

Each mission (seeded by its index) is run for both strategies on the closed loop of
vbs_bringup.closed_loop (the plant, the sim Uno's 16x reading, the driver's conversion and
allocator with its mass-step pulses, and vbs_control.depth_loop.DepthLoop: the node's own
code). A mission: a start at rest at the surface (60 %) or at 10-50 m, an idle there
(0-120 s at the surface), then two goals, each one of
- "normal": held until arrived + a hold of 30-60 s;
- "preempt": the next goal arrives 20-80 % into this one's time-optimal travel;
- "cancel": canceled 20-80 % into it, then 60 s to brake and hold;
targets on a 5 m grid 0-60 m (0 = the surface, then an idle of 0-120 s there), one of the
bench's disturbances (sea, fresh water, a density step, mass/drag model errors +-20 %,
3x sensor noise, a 2 N current) and its own noise seed.

Per goal, on the plant's TRUE depth:
- arrival ratio: first entry into +-0.5 m of the (clipped) target / the time-optimal
  move's entry (vbs_control.bounds.min_time_between_depths on the true plant, shot from the
  true state at the goal's start: moving and heavy for a preempting goal);
- overshoot past the target in the travel direction while the goal runs;
- hold RMS and valve edges a minute (vbs_control.metrics.leg_metrics' hold window: from
  settling, so the approach and the hold's entry are in it) for normal goals below the
  surface held >= 30 s;
- energy ratio: the pump energy of the leg (start to arrival + 30 s) / eq. 19 with the real
  pump curve and the leg's true peak dB (vbs_control.leg_energy);
- for cancels: the deepest point after the cancel minus the shortest stop the pump allows
  from the true state (full-voltage drain replayed on the plant).
Run in parallel (multiprocessing, one worker per core); P50 / P95 / max per strategy.
"""
from __future__ import annotations

import math
import multiprocessing as mp
import os
import random
from dataclasses import dataclass

import numpy as np
from vbs_bringup.closed_loop import Action, Scenario, simulate
from vbs_control.bounds import min_time_between_depths
from vbs_control.controllers import STRATEGIES
from vbs_control.leg_energy import LegEnergy
from vbs_control.metrics import leg_metrics
from vbs_control.model import VehicleModel
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile

from vbs_control import goal_events as ge

PROFILE_NAME = "standalone_vbs"
BAND_M = 0.5
TARGETS_M = tuple(range(0, 61, 5))
DISTURBANCES = (
    {}, {"water": "fresh"}, {"density_change_kgpm3": 10.0}, {"mass_scale": 1.2},
    {"mass_scale": 0.8}, {"drag_scale": 1.2}, {"drag_scale": 0.8}, {"noise_scale": 3.0},
    {"disturbance_force_n": 2.0})
GOALS_PER_MISSION = 2
METRICS = ("arrival_ratio", "overshoot_m", "hold_rms_m", "hold_edges_per_min",
           "energy_ratio", "cancel_stop_excess_m")


@dataclass
class Goal:
    kind: str            # normal | preempt | cancel
    target_m: float
    hold_s: float
    frac: float          # preempt / cancel at this fraction of the bound's travel time
    idle_after_s: float  # surface idle after a goal to 0 m


def plan_mission(index: int) -> tuple[Scenario, float, list[Goal]]:
    rng = random.Random(1000 + index)
    surface = rng.random() < 0.6
    start = 0.0 if surface else float(rng.choice(range(10, 51, 5)))
    idle = rng.uniform(0.0, 120.0) if surface else rng.uniform(0.0, 20.0)
    dist = dict(rng.choice(DISTURBANCES))
    if "density_change_kgpm3" in dist:
        dist["density_change_time_s"] = rng.uniform(0.0, 200.0)
    scn = Scenario(f"mc{index}", start, start, seed=index + 1, **dist)
    goals, depth = [], start
    for _ in range(GOALS_PER_MISSION):
        target = float(rng.choice([t for t in TARGETS_M if abs(t - depth) >= 5]))
        kind = rng.choices(("normal", "preempt", "cancel"), weights=(0.5, 0.25, 0.25))[0]
        goals.append(Goal(kind, target, rng.uniform(30.0, 60.0), rng.uniform(0.2, 0.8),
                          rng.uniform(0.0, 120.0) if target == 0.0 else 0.0))
        depth = target
    goals[-1].kind = "normal"
    return scn, idle, goals


class MissionScript:
    """Sends the goals as the mission says, reacting to arrivals (closed_loop script)."""

    def __init__(self, goals: list[Goal], idle_s: float, bound_s):
        self.goals, self.bound_s = goals, bound_s
        self.i = -1
        self.next_t = idle_s
        self.done = False
        self.log: list[dict] = []      # per goal: id, kind, start time, cancel time
        self._arrived_t: float | None = None

    def poll(self, t_s, loop, state, events) -> list[Action]:
        for ev in events:
            if self.i >= 0 and ev.goal_id == f"m{self.i}" and ev.event == ge.EVENT_ARRIVED:
                self._arrived_t = t_s
        g = self.goals[self.i] if self.i >= 0 else None
        if g is not None and self.next_t is None:
            if g.kind == "normal" and self._arrived_t is not None:
                self.next_t = self._arrived_t + g.hold_s + g.idle_after_s
            elif g.kind in ("preempt", "cancel") and "t_action" not in self.log[-1]:
                travel = self.bound_s(state.depth_m, g.target_m)
                t_act = self.log[-1]["t_start"] + g.frac * travel
                self.log[-1]["t_action"] = t_act
                self.next_t = t_act if g.kind == "preempt" else t_act + 60.0
                if g.kind == "cancel":
                    return [Action(t_act, "cancel")]
        if self.next_t is not None and t_s >= self.next_t - 1e-9:
            if self.i + 1 >= len(self.goals):
                self.done = True
                return []
            self.i += 1
            g = self.goals[self.i]
            self.next_t, self._arrived_t = None, None
            self.log.append({"id": f"m{self.i}", "kind": g.kind, "t_start": t_s,
                             "target": g.target_m})
            return [Action(t_s, "goal", ge.GoalSpec(g.target_m, 1e6, BAND_M, 1e6),
                           goal_id=f"m{self.i}")]
        return []


_MODEL = {}
RATE_TABLE_STEP_PA = 100.0     # [Pa] the bound's rate table: ~1 cm of depth a cell


@dataclass(frozen=True)
class _TabulatedRates(VehicleModel):
    """The bound's model with ``max_rate_exact_kgps`` tabulated: a path's flow is a function
    of the sea - tank pressure difference alone (pump curve and orifice, vbs_sim.valves), so
    one table per direction over it, linear in a 100 Pa cell (the pump head limit applied
    exactly). The bound's RK4 asks ~160 000 times a mission: with the exact rate the
    bounds were ~45 % of the Monte Carlo's time. Within 1e-4 of the exact rate (checked at
    build time over the table's midpoints)."""

    @classmethod
    def of(cls, m: VehicleModel) -> _TabulatedRates:
        fast = cls(**{f: getattr(m, f) for f in m.__dataclass_fields__})
        lo = m.sea_pressure_pa(0.0) - m.tank_pressure_pa(m.water_max_kg) - 1e4
        hi = m.sea_pressure_pa(2.0 * m.rated_depth_m) - m.tank_pressure_pa(m.water_min_kg) + 1e4
        dp = np.arange(lo, hi + RATE_TABLE_STEP_PA, RATE_TABLE_STEP_PA)
        tables = {d: np.array([fast._rate_at_dp(d, x) for x in dp]) for d in (1, -1)}
        object.__setattr__(fast, "_dp0", float(dp[0]))
        object.__setattr__(fast, "_tables", {d: t.tolist() for d, t in tables.items()})
        mid = dp[:-1] + 0.5 * RATE_TABLE_STEP_PA
        for d in (1, -1):
            exact = np.array([fast._rate_at_dp(d, x) for x in mid[::50]])
            table = np.array([fast._lookup(d, x) for x in mid[::50]])
            assert np.all(np.abs(table - exact) <= 1e-4 * max(np.max(exact), 1e-9) + 1e-7)
        return fast

    def _rate_at_dp(self, direction: int, dp_pa: float) -> float:
        p_tank = self.atmospheric_pressure_pa + 1e6            # any pair with this difference
        p_sea = p_tank + dp_pa
        q_in, _, _ = self.circuit.flows(self.pump.max_voltage_v, direction, direction > 0,
                                        direction < 0, p_sea, p_tank, self.density_kgpm3)
        return max(direction * q_in, 0.0) * self.density_kgpm3

    def _lookup(self, direction: int, dp_pa: float) -> float:
        table = self._tables[direction]
        x = (dp_pa - self._dp0) / RATE_TABLE_STEP_PA
        i = min(max(int(x), 0), len(table) - 2)
        f = x - i
        return table[i] + f * (table[i + 1] - table[i])

    def max_rate_exact_kgps(self, direction: int, depth_m: float, water_mass_kg: float) -> float:
        dp = self.sea_pressure_pa(depth_m) - self.tank_pressure_pa(water_mass_kg)
        head = -dp if direction > 0 else dp
        if head > self.pump_max_pressure_pa:
            return 0.0
        return self._lookup(direction, dp)


def _model() -> VehicleModel:
    if "m" not in _MODEL:
        _MODEL["m"] = VehicleModel.from_profile(load_profile(PROFILE_NAME))
        _MODEL["e"] = LegEnergy.from_profile(load_profile(PROFILE_NAME))
        _MODEL["bound"] = _TabulatedRates.of(_MODEL["m"])
    return _MODEL["m"]


def _bound_model() -> VehicleModel:
    _model()
    return _MODEL["bound"]


_BOUNDS: dict = {}


def _bound_entry_s(z0, target, w0=0.0, b0=0.0) -> float:
    """The bound's entry into the band; from (near) rest cached on a 0.5 m grid."""
    if abs(w0) < 0.01 and abs(b0) < 0.01:
        key = (round(2.0 * max(z0, 0.0)) / 2.0, target)
        if key not in _BOUNDS:
            _BOUNDS[key] = _bound_entry_exact_s(key[0], target)
        return _BOUNDS[key]
    return _bound_entry_exact_s(z0, target, w0, b0)


def _bound_entry_exact_s(z0, target, w0=0.0, b0=0.0) -> float:
    for dt in (0.5,):
        try:
            b = min_time_between_depths(_bound_model(), max(z0, 0.0), target, dt_s=dt,
                                        start_velocity_mps=w0, start_buoyancy_kg=b0)
            break
        except RuntimeError:       # the shooting did not converge: a finer step
            continue
    else:
        return math.nan
    inside = np.abs(b.depth_m - target) <= BAND_M
    return float(b.t_s[np.argmax(inside)]) if inside.any() else float(b.time_s)


def _rough_travel_s(z0, target) -> float:
    return 10.0 + 2.2 * abs(target - z0)     # for scheduling only (fast legs ~0.5 m/s)


def _min_stop_m(profile, z, w, water) -> float:
    plant = Plant(profile, initial_depth_m=max(z, 0.0), initial_water_mass_kg=water, seed=0,
                  initial_heave_velocity_mps=w)
    drain = ActuatorCommand(profile.pump.max_voltage_v, -1 if w > 0 else 1, w < 0, w > 0)
    ext = z
    for _ in range(3000):
        s = plant.step(0.1, drain)
        ext = max(ext, s.depth_m) if w > 0 else min(ext, s.depth_m)
        if s.heave_velocity_mps * w <= 0.0:
            break
    return ext


def _name(scn: Scenario) -> str:
    for key, label in (("water", "fresh"), ("density_change_kgpm3", "density"),
                       ("mass_scale", "mass"), ("drag_scale", "drag"),
                       ("noise_scale", "noise"), ("disturbance_force_n", "current")):
        value = getattr(scn, key)
        if value not in ("sea", 0.0, 1.0):
            return f"{label} {value:g}" if not isinstance(value, str) else label
    return "sea"


def run_mission(args) -> list[dict]:
    index, strategy = args
    scn, idle, goals = plan_mission(index)
    script = MissionScript(goals, idle, _rough_travel_s)
    duration = idle + sum(_rough_travel_s(0, g.target_m) * 2 + g.hold_s + g.idle_after_s + 70
                          for g in goals) + 200.0
    run = simulate([], duration, scn, strategy, script=script)
    profile = load_profile(PROFILE_NAME, {"sea.density_kgpm3": 1000.0}
                           if scn.water == "fresh" else None)
    neutral = profile.neutral_water_mass_kg
    _model()
    energy: LegEnergy = _MODEL["e"]
    rows = []
    t = run.t_s
    for k, entry in enumerate(script.log):
        t0 = entry["t_start"]
        t1 = script.log[k + 1]["t_start"] if k + 1 < len(script.log) else t[-1]
        sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        if sel.sum() < 3:
            continue
        i0 = int(np.argmax(sel))
        res = run.results.get(entry["id"])
        target = (res.final_depth_m - res.final_error_m) if res else entry["target"]
        z, w = run.depth_m[sel], run.true_velocity_mps[sel]
        b0 = run.water_mass_kg[i0] - neutral
        row = {"mission": index, "strategy": strategy, "kind": entry["kind"],
               "disturbance": _name(scn),
               "start_m": float(z[0]), "target_m": float(target), "idle_s": idle if k == 0
               else 0.0, **{m: math.nan for m in METRICS}}
        tt = t[sel] - t0
        end = np.inf
        if entry["kind"] in ("preempt", "cancel"):
            end = entry.get("t_action", np.inf) - t0
        inside = np.abs(z - target) <= BAND_M
        if entry["kind"] != "cancel" and inside[tt <= end].any():
            arrival = float(tt[np.argmax(inside)])
            bound = _bound_entry_s(float(z[0]), target, float(w[0]), float(b0))
            row["arrival_ratio"] = arrival / bound if bound > 1.0 else math.nan
        s = 1.0 if target >= z[0] else -1.0
        upto = tt <= end
        if entry["kind"] != "cancel":
            row["overshoot_m"] = float(max(0.0, np.max(s * (z[upto] - target))))
        if entry["kind"] == "normal" and tt[-1] >= 30.0 and target > 0.0:
            m = leg_metrics(t[sel], z, target, fill_valve=run.fill_valve[sel],
                            drain_valve=run.drain_valve[sel], tolerance_m=BAND_M,
                            t_end_s=t1 if k + 1 < len(script.log) else None)
            if m.hold_duration_s >= 30.0:
                row["hold_rms_m"] = m.hold_rms_m
                row["hold_edges_per_min"] = m.hold_valve_switchings_per_min
            if not math.isnan(m.arrival_time_s) and abs(target - z[0]) >= 5.0:
                i_end = int(np.searchsorted(t, t0 + m.arrival_time_s + 30.0))
                i_end = min(i_end, len(t) - 1)
                leg_b = run.net_buoyancy_kg[i0:i_end + 1]
                peak = float(np.max(s * leg_b)) if leg_b.size else 0.0
                e19 = energy.eq19_pump_j(float(z[0]), target, peak)
                e_leg = run.pump_energy_j[i_end] - run.pump_energy_j[i0]
                if e19 > 0.0:
                    row["energy_ratio"] = e_leg / e19
        if entry["kind"] == "cancel" and "t_action" in entry:
            ic = int(np.searchsorted(t, entry["t_action"]))
            if ic < len(t) - 1:
                zc, wc = run.depth_m[ic], run.true_velocity_mps[ic]
                stop = _min_stop_m(profile, zc, wc, run.water_mass_kg[ic])
                after = run.depth_m[ic:np.searchsorted(t, entry["t_action"] + 60.0)]
                ext = np.max(after) if wc > 0 else np.min(after)
                row["cancel_stop_excess_m"] = float((ext - stop) * (1 if wc > 0 else -1))
        rows.append(row)
    return rows


def run_montecarlo(n_missions: int, workers: int | None = None) -> list[dict]:
    jobs = [(i, name) for i in range(n_missions) for name in STRATEGIES]
    workers = workers or os.cpu_count() or 1
    if workers <= 1:
        return [r for job in jobs for r in run_mission(job)]
    with mp.get_context("fork").Pool(workers) as pool:
        return [r for rows in pool.imap_unordered(run_mission, jobs, chunksize=2)
                for r in rows]


def summary(rows: list[dict]) -> list[dict]:
    out = []
    for name in STRATEGIES:
        for metric in METRICS:
            v = np.array([r[metric] for r in rows if r["strategy"] == name], dtype=float)
            v = v[np.isfinite(v)]
            if v.size == 0:
                continue
            out.append({"strategy": name, "metric": metric, "n": int(v.size),
                        "p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)),
                        "max": float(np.max(v))})
    return out
