"""Speed of the physics core, as ratios against baselines run in the same process.

    .venv/bin/python bench/bench_physics.py [--dives 1000] [--seconds 60] [--json PATH]

Baseline: the scalar heave RK4 (``vbs_sim.heave.rk4_step``) looped over every dive.
Reported: the vectorised batch (``vbs_sim.batch``) speed-up over that loop; the full Plant
step (heave + tank + pumps/valves + sensors) cost relative to the bare heave step; and the
Plant's real-time factor at the node's 100 Hz (simulated seconds per wall second). Numbers
are machine-dependent: only the ratios are meant to be compared.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from vbs_sim.batch import BatchParams, simulate_dives
from vbs_sim.heave import HeaveParams, rk4_step
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import load_profile


def timed(fn, *args, **kwargs) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, out


def scalar_dives(d_b: np.ndarray, hp: HeaveParams, n_steps: int, dt: float) -> np.ndarray:
    z_end = np.empty(d_b.size)
    for i, x in enumerate(d_b.tolist()):
        z, w = 0.0, 0.0
        for _ in range(n_steps):
            z, w = rk4_step(z, w, dt, x, hp)
        z_end[i] = z
    return z_end


def plant_run(profile, n_steps: int, dt: float) -> float:
    plant = Plant(profile, seed=0)
    fill = ActuatorCommand(12.0, +1, True, False)
    drain = ActuatorCommand(12.0, -1, False, True)
    for k in range(n_steps):
        plant.step(dt, fill if (k // 2000) % 2 == 0 else drain)
    return plant.state.depth_m


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dives", type=int, default=1000, help="dives in the sweep")
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated time per dive [s]")
    ap.add_argument("--dt", type=float, default=0.05, help="sweep step [s]")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)

    profile = load_profile("standalone_vbs")
    hp = HeaveParams.from_profile(profile)
    d_b = np.linspace(0.5, 2.5, args.dives)
    n_steps = int(round(args.seconds / args.dt))

    # the scalar loop is slow: time a subset and scale (per dive cost is constant)
    n_scalar = max(1, min(args.dives, 50))
    t_scalar, z_scalar = timed(scalar_dives, d_b[:n_scalar], hp, n_steps, args.dt)
    t_scalar_all = t_scalar * args.dives / n_scalar
    params = BatchParams.from_profile(profile, d_b, surface=False)
    t_batch, res = timed(simulate_dives, params, args.seconds, args.dt, record_every=n_steps)
    agree = float(np.max(np.abs(res.depth_m[-1, :n_scalar] - z_scalar)))

    n_plant = 20000
    t_heave, _ = timed(scalar_dives, d_b[:1], hp, n_plant, 0.01)
    t_plant, _ = timed(plant_run, profile, n_plant, 0.01)
    results = {
        "dives": args.dives, "simulated_s_per_dive": args.seconds, "dt_s": args.dt,
        "batch_speedup_vs_scalar_loop": t_scalar_all / t_batch,
        "batch_vs_scalar_max_depth_difference_m": agree,
        "plant_step_cost_vs_heave_step": t_plant / t_heave,
        "plant_realtime_factor_at_100hz": n_plant * 0.01 / t_plant,
        "plant_steps_per_s": n_plant / t_plant,
    }
    print(f"batch sweep of {args.dives} dives x {args.seconds:g} s (dt {args.dt} s): "
          f"{results['batch_speedup_vs_scalar_loop']:.1f}x the scalar RK4 loop "
          f"(max depth difference {agree:.1e} m)")
    print(f"Plant.step costs {results['plant_step_cost_vs_heave_step']:.1f}x a bare heave "
          f"RK4 step; real-time factor at 100 Hz: "
          f"{results['plant_realtime_factor_at_100hz']:.0f}x "
          f"({results['plant_steps_per_s']:.0f} steps/s)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
