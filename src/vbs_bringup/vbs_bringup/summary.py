"""The post-run summary the launcher prints and leaves in the run folder: per-leg metrics
from the recorded bag (vbs_control.metrics via vbs_bringup.bag.analysis, the same code as
`make analyze`) next to what the controller reported live, a depth/ballast plot, and
summary.json. The launcher runs it in a process of its own (``python -m vbs_bringup.summary
RUN_DIR --wall-time-s S``), so pandas and matplotlib stay out of the launcher's."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from vbs_bringup.analyze import print_metrics
from vbs_bringup.bag.analysis import leg_table, load_run
from vbs_bringup.bag.plots import plot_run
from vbs_bringup.bag.reader import BagError


def _clean(value):
    """JSON has no NaN: None in its place."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def summarize_run(run_dir: Path, wall_time_s: float | None = None) -> bool:
    """Write summary.json and summary.png into run_dir and print the leg table.
    Returns False when the bag cannot be read or a mission leg failed."""
    run_dir = Path(run_dir)
    live = {}
    if (run_dir / "mission.json").exists():
        live = json.loads((run_dir / "mission.json").read_text())
    try:
        run = load_run(run_dir / "bag", name=run_dir.name)
    except BagError as exc:
        print(f"[summary] cannot read the bag: {exc}")
        return False
    legs = leg_table(run)
    print_metrics(legs)
    clock = run.tables.get("/clock")
    sim_s = float(clock["t_s"].max()) if clock is not None and not clock.empty else math.nan
    summary = {
        "run": run_dir.name,
        "mission": live.get("mission"),
        "sim_time_s": sim_s,
        "wall_time_s": wall_time_s,
        "real_time_factor": sim_s / wall_time_s if wall_time_s and sim_s == sim_s else None,
        "legs_from_bag": legs.to_dict(orient="records"),
        "legs_live": live.get("legs", []),
        "bag": str(run_dir / "bag"),
        "plot": str(run_dir / "summary.png"),
    }
    plot_run(run, run_dir / "summary.png")
    (run_dir / "summary.json").write_text(json.dumps(_clean(summary), indent=2))
    if summary["real_time_factor"]:
        print(f"[summary] {sim_s:.0f} s simulated in {wall_time_s:.0f} s wall "
              f"(x{summary['real_time_factor']:.1f} real time)")
    print(f"[summary] wrote {run_dir / 'summary.json'} and {run_dir / 'summary.png'}")
    live_legs = live.get("legs", [])
    return bool(live_legs) and all(leg.get("success") for leg in live_legs)


def main(argv: list[str] | None = None) -> int:
    """Exit status 0 when the summary was written and every mission leg succeeded, else 1."""
    p = argparse.ArgumentParser(prog="python -m vbs_bringup.summary", description=__doc__)
    p.add_argument("run_dir", type=Path, help="the run folder (runs/<run name>)")
    p.add_argument("--wall-time-s", type=float, help="the run's wall time, for its rate")
    args = p.parse_args(argv)
    return 0 if summarize_run(args.run_dir, wall_time_s=args.wall_time_s) else 1


if __name__ == "__main__":
    sys.exit(main())
