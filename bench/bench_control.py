"""Control benchmark: every controller on every scenario, scored against the physical limit;
a seeded Monte Carlo of missions as users drive them; the time-versus-energy table.

Run: `make bench-control` (= .venv/bin/python bench/bench_control.py [--quick]
[--missions N] [--no-mc] [--no-energy]). Writes bench/results/control_bench.csv,
control_best_runs.png, control_montecarlo.csv (+ _summary.csv) and control_energy.csv, and
prints the tables. The Monte Carlo (bench_montecarlo.py: 100 missions x 2 strategies = 200
runs by default, in parallel on every core) reports P50/P95/max of the arrival ratio,
overshoot, hold RMS, valve edges a minute, energy ratio and the cancel's stop excess. Each run is the closed loop of vbs_bringup.closed_loop (real vbs_sim.Plant, the
driver's sensor conversion and BallastAllocator, the EKF and the controller at 10 Hz).
Bound: vbs_control.bounds.min_time_between_depths on the TRUE plant; "arr/bound" divides
the arrival time (first entry into +-0.5 m) by the time the time-optimal move-and-stop
enters the same band. Energies: eq. 19 with the bound's peak |dB| at the deeper depth,
eq. 20 at the run's mean speed over the distance (vbs_sim.energy).
"""
from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import bench_montecarlo as mc
import numpy as np
from vbs_bringup.closed_loop import FRESH_WATER_DENSITY_KGPM3, Scenario, run_scenario
from vbs_control.bounds import (
    min_time_between_depths,
    propeller_energy_eq20_j,
    vbs_energy_eq19_j,
)
from vbs_control.controllers import STRATEGIES
from vbs_control.leg_energy import LegEnergy
from vbs_control.model import VehicleModel
from vbs_sim.profile import load_profile

from vbs_control import goal_events as ge

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def scenarios(quick: bool) -> list[Scenario]:
    base = [Scenario("sea 0->10", 0, 10), Scenario("sea 0->30", 0, 30),
            Scenario("sea 0->60", 0, 60), Scenario("sea 60->20", 60, 20)]
    if quick:
        return base
    return base + [
        Scenario("fresh 0->30", 0, 30, water="fresh"),
        Scenario("density +10 kg/m3 @60 s 0->30", 0, 30, density_change_kgpm3=10.0,
                 density_change_time_s=60.0),
        Scenario("mass +20% 0->30", 0, 30, mass_scale=1.2),
        Scenario("mass -20% 0->30", 0, 30, mass_scale=0.8),
        Scenario("drag +20% 0->30", 0, 30, drag_scale=1.2),
        Scenario("drag -20% 0->30", 0, 30, drag_scale=0.8),
        Scenario("noise x3 0->30", 0, 30, noise_scale=3.0),
        Scenario("current 2 N 0->30", 0, 30, disturbance_force_n=2.0),
    ]


def _run(job):
    scn, name = job
    return (scn.name, name), run_scenario(scn, name)


ENERGY_SPEEDS_MPS = (0.3, 0.2, 0.1, 0.05)    # economy cruise speeds of the time-energy table


def _energy_leg(job):
    """One 0 -> z leg in a mode: arrival, pump energy to arrival + 30 s, eq. 19 / 20."""
    z, speed = job
    over = {} if speed is None else {"economy_speed_mps": speed}
    mode = ge.ENERGY_MODE_FAST if speed is None else ge.ENERGY_MODE_ECONOMY
    duration = None if speed is None else 90.0 + 2.5 * z / speed
    run = run_scenario(Scenario(f"0->{z}", 0.0, z, hold_s=60.0, energy_mode=mode),
                       "cascaded_pid", controller_overrides=over, duration_s=duration)
    m, t = run.metrics, run.t_s
    i_end = min(len(t) - 1, int(np.searchsorted(t, t[0] + m.arrival_time_s + 30.0)))
    peak = float(np.max(run.net_buoyancy_kg[:i_end + 1]))
    target = run.setpoint_m[0]
    le = LegEnergy.from_profile(load_profile("standalone_vbs"))
    e = float(run.pump_energy_j[i_end])
    e19 = le.eq19_pump_j(0.0, target, peak)
    e20 = le.eq20_j(target, target / m.arrival_time_s)
    return {"leg": f"0->{z:g}", "mode": "fast" if speed is None else f"economy {speed:g} m/s",
            "arrival_s": m.arrival_time_s, "overshoot_m": m.overshoot_m, "peak_db_kg": peak,
            "pump_energy_j": e, "eq19_ideal_j": le.eq19_ideal_j(0.0, target, peak),
            "eq19_pump_j": e19, "eq20_j": e20, "energy_over_eq19": e / e19,
            "energy_over_eq20": e / e20}


def _pool():
    return mp.get_context("fork").Pool(os.cpu_count() or 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the four sea-water steps")
    ap.add_argument("--missions", type=int, default=100,
                    help="Monte Carlo missions (each run for both strategies)")
    ap.add_argument("--no-mc", action="store_true", help="skip the Monte Carlo")
    ap.add_argument("--no-energy", action="store_true", help="skip the time-energy table")
    args = ap.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows, runs, bounds = [], {}, {}
    t0 = time.monotonic()
    jobs = [(scn, name) for scn in scenarios(args.quick) for name in STRATEGIES]
    with _pool() as pool:
        done = dict(pool.map(_run, jobs))
    for scn in scenarios(args.quick):
        key = (scn.start_depth_m, scn.target_depth_m, scn.water)
        if key not in bounds:
            over = {"sea.density_kgpm3": FRESH_WATER_DENSITY_KGPM3} if scn.water == "fresh" else None
            prof = load_profile("standalone_vbs", over)
            b = min_time_between_depths(VehicleModel.from_profile(prof), scn.start_depth_m,
                                        scn.target_depth_m)
            entry = b.t_s[np.argmax(np.abs(b.depth_m - scn.target_depth_m) <= 0.5)]
            bounds[key] = (b, float(entry), prof)
        b, entry, prof = bounds[key]
        distance = abs(scn.target_depth_m - scn.start_depth_m)
        e19 = vbs_energy_eq19_j(b.peak_buoyancy_kg, max(scn.start_depth_m, scn.target_depth_m),
                                prof.sea.gravity_mps2)
        for name in STRATEGIES:
            run = done[(scn.name, name)]
            m = run.metrics
            speed = distance / m.arrival_time_s if m.arrival_time_s > 0 else float("nan")
            e20 = propeller_energy_eq20_j(
                speed, distance, density_kgpm3=prof.surface_density_kgpm3,
                drag_coefficient=prof.hull.drag_coefficient,
                projected_area_m2=prof.hull.projected_area_m2,
                efficiency=prof.design.propeller_efficiency,
                no_load_energy_j=prof.design.propeller_no_load_energy_j)
            rows.append({
                "scenario": scn.name, "controller": name,
                "arrival_s": m.arrival_time_s, "bound_entry_s": entry,
                "bound_stop_s": b.time_s, "arrival_over_bound": m.arrival_time_s / entry,
                "overshoot_m": m.overshoot_m, "settling_s": m.settling_time_s,
                "hold_rms_m": m.hold_rms_m, "hold_switch_per_min": m.hold_valve_switchings_per_min,
                "valve_switchings": m.valve_switchings, "pump_energy_j": m.pump_energy_j,
                "eq19_j": e19, "eq20_j": e20, "energy_over_eq19": m.pump_energy_j / e19,
                "energy_over_eq20": m.pump_energy_j / e20,
                "max_tank_pressure_bar": m.max_tank_pressure_pa / 1e5})
            runs[(scn.name, name)] = run
            print(f"  {scn.name:32s} {name:13s} done ({time.monotonic() - t0:5.1f} s)",
                  file=sys.stderr)
    with open(RESULTS / "control_bench.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    cols = [("scenario", 32, "s"), ("controller", 13, "s"), ("arrival_s", 7, ".1f"),
            ("bound_entry_s", 7, ".1f"), ("arrival_over_bound", 6, ".2f"),
            ("overshoot_m", 6, ".2f"), ("settling_s", 7, ".1f"), ("hold_rms_m", 6, ".3f"),
            ("hold_switch_per_min", 6, ".1f"), ("pump_energy_j", 7, ".0f"),
            ("energy_over_eq19", 6, ".1f"), ("energy_over_eq20", 6, ".2f")]
    heads = ["scenario", "controller", "arr s", "opt s", "ratio", "os m", "settle", "rms m",
             "sw/min", "E J", "E/e19", "E/e20"]
    print(" | ".join(f"{h:>{c[1]}s}" for h, c in zip(heads, cols, strict=True)))
    for r in rows:
        print(" | ".join(f"{r[k]:>{wd}{f}}" for k, wd, f in cols))
    _plot(rows, runs)
    print(f"wrote {RESULTS / 'control_bench.csv'} and control_best_runs.png "
          f"({time.monotonic() - t0:.0f} s)")
    if not args.no_energy:
        _energy_table()
    if not args.no_mc:
        _montecarlo(args.missions)
    return 0


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _energy_table() -> None:
    t0 = time.monotonic()
    jobs = [(z, s) for z in (30.0, 60.0) for s in (None, *ENERGY_SPEEDS_MPS)]
    with _pool() as pool:
        rows = pool.map(_energy_leg, jobs)
    _write_csv(RESULTS / "control_energy.csv", rows)
    print("\ntime versus energy (cascaded_pid; pump energy to arrival + 30 s; eq. 19 with "
          "the leg's true peak dB: ideal dB g H and with the real pump curve; eq. 20 at the "
          "leg's mean speed)")
    print(f"{'leg':6s} | {'mode':18s} | {'arr s':>6s} | {'os m':>5s} | {'dB kg':>5s} | "
          f"{'E J':>6s} | {'e19 id':>6s} | {'e19 pump':>8s} | {'e20 J':>6s} | "
          f"{'E/e19p':>6s} | {'E/e20':>5s}")
    for r in rows:
        print(f"{r['leg']:6s} | {r['mode']:18s} | {r['arrival_s']:6.1f} | "
              f"{r['overshoot_m']:5.2f} | {r['peak_db_kg']:5.2f} | {r['pump_energy_j']:6.0f} |"
              f" {r['eq19_ideal_j']:6.0f} | {r['eq19_pump_j']:8.0f} | {r['eq20_j']:6.0f} | "
              f"{r['energy_over_eq19']:6.2f} | {r['energy_over_eq20']:5.2f}")
    print(f"wrote {RESULTS / 'control_energy.csv'} ({time.monotonic() - t0:.0f} s)")


def _montecarlo(n_missions: int) -> None:
    t0 = time.monotonic()
    rows = mc.run_montecarlo(n_missions)
    rows.sort(key=lambda r: (r["mission"], r["strategy"]))
    _write_csv(RESULTS / "control_montecarlo.csv", rows)
    summ = mc.summary(rows)
    _write_csv(RESULTS / "control_montecarlo_summary.csv", summ)
    n_runs = n_missions * len(STRATEGIES)
    print(f"\nMonte Carlo: {n_missions} missions x {len(STRATEGIES)} strategies = {n_runs} "
          f"runs, {len(rows)} goals ({time.monotonic() - t0:.0f} s on {os.cpu_count()} cores)")
    print(f"{'strategy':13s} | {'metric':22s} | {'n':>4s} | {'P50':>7s} | {'P95':>7s} | "
          f"{'max':>7s}")
    for r in summ:
        print(f"{r['strategy']:13s} | {r['metric']:22s} | {r['n']:4d} | {r['p50']:7.3f} | "
              f"{r['p95']:7.3f} | {r['max']:7.3f}")
    print(f"wrote {RESULTS / 'control_montecarlo.csv'}")


def _plot(rows, runs) -> None:
    import matplotlib  # optional dependency: only the plot needs matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # optional dependency: see above

    names = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.4 * len(names)), squeeze=False)
    for ax, scn in zip(axes[:, 0], names, strict=True):
        cands = [r for r in rows if r["scenario"] == scn]
        # best: smallest hold RMS among the runs that settled, else the smallest final error
        best = min(cands, key=lambda r: (np.isnan(r["hold_rms_m"]), r["hold_rms_m"]
                                         if not np.isnan(r["hold_rms_m"]) else 0.0))
        run = runs[(scn, best["controller"])]
        ax.plot(run.t_s, run.depth_m, label="depth (true)")
        ax.plot(run.t_s, run.reference_m, "--", label="reference")
        ax.plot(run.t_s, run.setpoint_m, ":", label="setpoint")
        ax.invert_yaxis()
        ax.set_ylabel("depth [m]")
        ax.set_title(f"{scn}: {best['controller']}", fontsize=9)
        ax2 = ax.twinx()
        ax2.plot(run.t_s, run.net_buoyancy_kg, color="grey", lw=0.8, label="dB (true)")
        ax2.set_ylabel("dB [kg]")
        ax.legend(loc="lower right", fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(RESULTS / "control_best_runs.png", dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
