"""The stopping-distance envelope's trade-off (the loop's ``max_stop_distance_m``): arrival
against the time-optimal bound versus how far a cancel mid-travel goes on.

Run: `.venv/bin/python bench/bench_stop_envelope.py [--distances 0,2,3,4,6,10] [--jobs 2]`.
Writes bench/results/stop_envelope.csv and prints the tables. Every run is the closed loop
of vbs_bringup.closed_loop (real vbs_sim.Plant, the driver's conversion and allocator, the
EKF and DepthLoop at 10 Hz), the envelope set through vbs_control.loop_config.LoopConfig:
- arrival legs (0 -> 10 after a 20 s idle at the surface: the issue's graph test; 0 -> 10,
  0 -> 30, 0 -> 60 from t = 0: the bench's): arrival (first entry into +-0.5 m) over the
  bench's bound (bounds.min_time_between_depths on the true plant, WITHOUT the envelope:
  what the hardware allows), overshoot;
- cancel legs: a goal canceled when the TRUE depth passes a depth (descents and ascents);
  stop = the farthest point after the cancel minus the depth at cancel [m], next to the
  physical minimum (the true state at the cancel replayed with the pump at full voltage
  against the motion, no delay: bench_montecarlo._min_stop_m).
"""
from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import time
from pathlib import Path

import bench_montecarlo as mc
import numpy as np
from vbs_bringup.closed_loop import Action, Scenario, run_scenario, simulate
from vbs_control.loop_config import LoopConfig
from vbs_sim.profile import load_profile

from vbs_control import goal_events as ge

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
DISTANCES_M = (0.0, 2.0, 3.0, 4.0, 6.0, 10.0)
# (name, start depth, target, idle before the goal [s])
ARRIVALS = (("0->10 idle 20 s", 0.0, 10.0, 20.0), ("0->10", 0.0, 10.0, 0.0),
            ("0->30", 0.0, 30.0, 0.0), ("0->60", 0.0, 60.0, 0.0))
# (name, start depth, target, the true depth at which the goal is canceled)
CANCELS = (("0->30 cancel @11", 0.0, 30.0, 11.0), ("0->30 cancel @13", 0.0, 30.0, 13.0),
           ("0->30 cancel @15", 0.0, 30.0, 15.0), ("0->10 cancel @5", 0.0, 10.0, 5.0),
           ("30->0 cancel @19", 30.0, 0.0, 19.0), ("30->0 cancel @15", 30.0, 0.0, 15.0),
           ("20->10 cancel @15", 20.0, 10.0, 15.0))
GOAL_AT_S = 5.0          # cancel legs: the goal after this idle [s]
AFTER_CANCEL_S = 90.0    # ... and the run this long after the cancel [s]


class CancelAt:
    """closed_loop script: cancels the goal when the true depth passes ``depth_m``."""

    def __init__(self, depth_m: float, direction: int):
        self.depth_m, self.direction = depth_m, direction
        self.t_c = None
        self.done = False

    def poll(self, t_s, loop, state, events):
        if self.t_c is None:
            if t_s > GOAL_AT_S and self.direction * (state.depth_m - self.depth_m) >= 0.0:
                self.t_c = t_s
                return [Action(t_s, "cancel")]
        elif t_s >= self.t_c + AFTER_CANCEL_S:
            self.done = True
        return []


def arrival_row(job) -> dict:
    (name, z0, target, idle), distance = job
    run = run_scenario(Scenario(name, z0, target, idle_s=idle), "cascaded_pid",
                       loop_config=LoopConfig(max_stop_distance_m=distance))
    m = run.metrics
    bound = mc._bound_entry_s(z0, target)
    return {"distance_m": distance, "leg": name, "arrival_s": m.arrival_time_s,
            "bound_entry_s": bound, "arrival_over_bound": m.arrival_time_s / bound,
            "overshoot_m": m.overshoot_m, "peak_db_kg": float(np.max(np.abs(run.net_buoyancy_kg))),
            "hold_rms_m": m.hold_rms_m}


def cancel_row(job) -> dict:
    (name, z0, target, z_cancel), distance = job
    direction = 1 if target > z0 else -1
    script = CancelAt(z_cancel, direction)
    spec = ge.GoalSpec(target, hold_time_s=1e6, tolerance_m=0.5, timeout_s=1e6)
    run = simulate([Action(GOAL_AT_S, "goal", spec, goal_id="goal")], 600.0,
                   Scenario(name, z0, target), "cascaded_pid", script=script,
                   loop_config=LoopConfig(max_stop_distance_m=distance))
    t = run.t_s
    ic = int(np.searchsorted(t, script.t_c))
    zc, wc = float(run.depth_m[ic]), float(run.true_velocity_mps[ic])
    after = run.depth_m[ic:]
    far = float(np.max(after) if direction > 0 else np.min(after))
    phys = mc._min_stop_m(load_profile(mc.PROFILE_NAME), zc, wc, float(run.water_mass_kg[ic]))
    tail = run.depth_m[t >= t[-1] - 30.0]
    return {"distance_m": distance, "leg": name, "cancel_depth_m": zc,
            "cancel_speed_mps": abs(wc), "cancel_db_kg": float(run.net_buoyancy_kg[ic]),
            "stop_m": direction * (far - zc), "physical_min_stop_m": direction * (phys - zc),
            "final_depth_m": float(run.depth_m[-1]),
            "tail_span_m": float(np.max(tail) - np.min(tail))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--distances", default=",".join(f"{d:g}" for d in DISTANCES_M),
                    help="max_stop_distance_m values, comma separated (0 = off)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    args = ap.parse_args(argv)
    distances = [float(x) for x in args.distances.split(",")]
    t0 = time.monotonic()
    with mp.get_context("fork").Pool(args.jobs) as pool:
        arrivals = pool.map(arrival_row, [(leg, d) for d in distances for leg in ARRIVALS])
        cancels = pool.map(cancel_row, [(leg, d) for d in distances for leg in CANCELS])
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "stop_envelope.csv", "w", newline="") as f:
        keys = sorted({k for r in arrivals + cancels for k in r})
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(arrivals + cancels)
    print("| envelope | " + " | ".join(f"{a[0]} arr/bound (overshoot)" for a in ARRIVALS) + " |")
    print("|---" * (len(ARRIVALS) + 1) + "|")
    for d in distances:
        cells = [f"{r['arrival_over_bound']:.2f} ({r['overshoot_m']:.2f} m)"
                 for r in arrivals if r["distance_m"] == d]
        print(f"| {f'{d:g} m' if d else 'off'} | " + " | ".join(cells) + " |")
    print()
    print("| envelope | " + " | ".join(c[0] for c in CANCELS) + " |")
    print("|---" * (len(CANCELS) + 1) + "|")
    for d in distances:
        cells = [f"{r['stop_m']:.2f} m (min {r['physical_min_stop_m']:.2f}, "
                 f"{r['cancel_speed_mps']:.2f} m/s)" for r in cancels if r["distance_m"] == d]
        print(f"| {f'{d:g} m' if d else 'off'} | " + " | ".join(cells) + " |")
    print("\ntrade-off (arrival / bound, overshoot; cancel stop: min-max over the cancels)\n")
    print("| max_stop_distance_m | " + " | ".join(a[0] for a in ARRIVALS)
          + " | cancel stop [m] | speed at cancel [m/s] |")
    print("|---" * (len(ARRIVALS) + 3) + "|")
    for d in distances:
        cells = [f"{r['arrival_over_bound']:.2f}x, {r['overshoot_m']:.2f} m"
                 for r in arrivals if r["distance_m"] == d]
        stops = [r["stop_m"] for r in cancels if r["distance_m"] == d]
        speeds = [r["cancel_speed_mps"] for r in cancels if r["distance_m"] == d]
        print(f"| {f'{d:g} m' if d else 'off'} | " + " | ".join(cells)
              + f" | {min(stops):.2f}-{max(stops):.2f} | {min(speeds):.2f}-{max(speeds):.2f} |")
    print(f"\n{len(arrivals) + len(cancels)} runs in {time.monotonic() - t0:.0f} s; "
          f"{RESULTS / 'stop_envelope.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
