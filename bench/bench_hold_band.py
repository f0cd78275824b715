"""The depth hold's trade-off (``hold.band_m``): hold RMS against valve edges a minute, and
what of the RMS is the approach.

Run: `.venv/bin/python bench/bench_hold_band.py [--bands 0.06,0.08,0.1,0.12,0.15]
[--seeds 1-6] [--jobs 2]` (what `make bench-hold` runs). Writes bench/results/hold_band.csv
and prints the table. Every run is the closed loop of vbs_bringup.closed_loop (real
vbs_sim.Plant, the sim Uno's 16x reading, the driver's conversion, allocator with its
mass-step pulses and drain-path proof, the EKF and DepthLoop at 10 Hz) flying the demo's
mission (missions/default_dive.yaml: 30 m held 60 s, then 60 m, which the controller clips
to 59.5 m), cascaded_pid, one noise seed per run: the 59.5 m hold starts from a controller
that has held 30 m, as in `make demo`, not from a fresh filter at depth.

Per hold, on the plant's TRUE depth, in the window the README uses for the demo's holds
(60 s from the first entry into +-0.5 m of the setpoint: the approach's last 0.5 m is in
it), vbs_control.metrics.leg_metrics' hold metrics (what `make analyze` prints):
- hold RMS and valve edges a minute (fill and drain, both directions; the drain path's
  proof pulse and its refill are edges too);
- the landing (the first rest) and its error, the RMS from it on, and the approach's share
  of hold RMS (the window's RMS were the vehicle held the setpoint exactly from the landing
  on): the floor that no hold below it can remove.
"""
from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np
from vbs_bringup.closed_loop import LegSequence, Scenario, simulate
from vbs_control.metrics import leg_metrics

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
BANDS_M = (0.06, 0.08, 0.10, 0.12, 0.15)
LEGS = ((30.0, 60.0), (60.0, 60.0))   # the demo mission's first two legs (depth, hold [s])
DURATION_S = 330.0                     # [s] both holds' windows end by then
WINDOW_S = 60.0
ENTRY_M = 0.5


def hold_window(run, setpoint_m: float, after_s: float = 0.0) -> dict:
    """leg_metrics' hold metrics of the window (module docstring) of the hold at setpoint_m
    whose goal started at after_s."""
    t = run.t_s
    near = (np.abs(run.depth_m - setpoint_m) <= ENTRY_M) & (t >= after_s)
    i0 = int(np.argmax(near))
    m = leg_metrics(t[i0:], run.depth_m[i0:], setpoint_m, fill_valve=run.fill_valve[i0:],
                    drain_valve=run.drain_valve[i0:], tolerance_m=ENTRY_M,
                    t_end_s=float(t[i0]) + WINDOW_S)
    return {"rms_m": m.hold_rms_m, "edges_per_min": m.hold_valve_switchings_per_min,
            "rest_rms_m": m.hold_rest_rms_m, "approach_floor_m": m.hold_approach_rms_m,
            "landing_m": m.landing_error_m}


def run_one(job) -> list[dict]:
    band, seed = job
    script = LegSequence(LEGS)
    run = simulate([], DURATION_S, Scenario("hold", 0.0, LEGS[0][0], seed=seed),
                   "cascaded_pid", controller_overrides={"hold.band_m": band}, script=script)
    rows = []
    for k, start_s in enumerate(script.starts):
        setpoint = float(run.setpoint_m[-1]) if k == len(LEGS) - 1 else LEGS[k][0]
        rows.append({"band_m": band, "setpoint_m": setpoint, "seed": seed,
                     **hold_window(run, setpoint, start_s)})
    return rows


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi) + 1)) if hi else [int(s) for s in text.split(",")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bands", default=",".join(f"{b:g}" for b in BANDS_M))
    ap.add_argument("--seeds", default="1-6")
    ap.add_argument("--jobs", type=int, default=None)
    args = ap.parse_args()
    bands = [float(b) for b in args.bands.split(",")]
    jobs = [(b, s) for b in bands for s in _seeds(args.seeds)]
    t0 = time.monotonic()
    with mp.get_context("fork").Pool(args.jobs) as pool:
        rows = [row for rows in pool.map(run_one, jobs) for row in rows]
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "hold_band.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"hold band trade-off: {len(rows)} runs ({time.monotonic() - t0:.0f} s); mean "
          f"(max) over the seeds, 60 s windows from the 0.5 m entry")
    print(f"{'band m':>6s} | {'setpoint':>8s} | {'RMS m':>13s} | {'edges/min':>11s} | "
          f"{'landed RMS':>10s} | {'approach':>8s} | {'|landing| m':>11s}")
    for b in bands:
        for target in sorted({x["setpoint_m"] for x in rows}):
            r = [x for x in rows if x["band_m"] == b and x["setpoint_m"] == target]
            col = {k: np.array([x[k] for x in r]) for k in r[0]}
            print(f"{b:6.2f} | {target:8.1f} | {col['rms_m'].mean():.3f} ({col['rms_m'].max():.3f})"
                  f" | {col['edges_per_min'].mean():4.1f} ({col['edges_per_min'].max():4.1f})"
                  f" | {np.nanmean(col['rest_rms_m']):10.3f} | "
                  f"{col['approach_floor_m'].mean():8.3f} | "
                  f"{np.abs(col['landing_m']).mean():11.3f}")
    print(f"wrote {RESULTS / 'hold_band.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
