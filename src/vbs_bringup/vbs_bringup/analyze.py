"""``python -m vbs_bringup.analyze <bag folder>... [--out DIR] [--csv] [--parquet] [--html]``

Analyse recorded runs without ROS: per-leg metrics (printed, and written as
``metrics.csv``), one figure per run, an overlay of all runs when several are given, topic
tables on request, and an HTML report. By default everything goes to ``analysis/`` next to
the (first) bag: ``runs/<run>/analysis/`` for ``make analyze BAG=runs/<run>``.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pandas as pd

from vbs_bringup.bag.analysis import export_tables, leg_table, load_run
from vbs_bringup.bag.plots import plot_overlay, plot_run, write_html_report
from vbs_bringup.bag.reader import BagError

PIPED_TABLE_WIDTH = 160  # [characters]
COLUMNS = [("run", "run", ""), ("leg", "leg", ""), ("target_depth_m", "target [m]", ".1f"),
           ("arrival_time_s", "arrival [s]", ".1f"), ("overshoot_m", "overshoot [m]", ".3f"),
           ("settling_time_s", "settling [s]", ".1f"), ("hold_rms_m", "hold RMS [m]", ".3f"),
           ("hold_approach_rms_m", "approach share [m]", ".3f"),
           ("hold_rest_rms_m", "landed RMS [m]", ".3f"),
           ("final_error_m", "final err [m]", ".3f"), ("pump_energy_j", "pump energy [J]", ".0f"),
           ("valve_switchings", "valve sw.", "d"),
           ("hold_valve_switchings_per_min", "hold edges/min", ".1f"),
           ("max_tank_pressure_pa", "max tank p [kPa]", "kpa")]


def _fmt(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if spec == "kpa":
        return f"{value / 1e3:.1f}"
    return format(value, spec) if spec else str(value)


def print_metrics(metrics: pd.DataFrame) -> None:
    """The per-leg table on the terminal (rich when available)."""
    rows = [[_fmt(r[c], spec) for c, _, spec in COLUMNS] for _, r in metrics.iterrows()]
    try:
        from rich.console import Console  # optional dependency: a nicer table when present
        from rich.table import Table  # optional dependency: see above
    except ImportError:
        print("  ".join(h for _, h, _ in COLUMNS))
        for row in rows:
            print("  ".join(row))
        return
    table = Table(title="Per-leg metrics")
    for _, header, _ in COLUMNS:
        table.add_column(header, justify="right")
    for row in rows:
        table.add_row(*row)
    console = Console()
    if not console.is_terminal:  # piped/logged: do not squeeze the table into 80 columns
        console = Console(width=PIPED_TABLE_WIDTH)
    console.print(table)


def analyze(bags: list[str], out: str | None = None, *, csv: bool = False,
            parquet: bool = False, html: bool = True, tolerance_m: float | None = None,
            recover: bool = False) -> dict:
    """Run the analysis; returns {"metrics": DataFrame, "figures": [...], "out": Path}."""
    runs = [load_run(b, recover=recover) for b in bags]
    out_dir = Path(out) if out else runs[0].bag_path.parent / "analysis"
    out_dir.mkdir(parents=True, exist_ok=True)
    tables = [leg_table(r, tolerance_m=tolerance_m) for r in runs]
    metrics = pd.concat([t for t in tables if not t.empty] or [pd.DataFrame()],
                        ignore_index=True)
    metrics.to_csv(out_dir / "metrics.csv", index=False)
    figures = []
    for run in runs:
        png = out_dir / f"{run.name}.png"
        plot_run(run, png)
        figures.append(png)
        if csv or parquet:
            export_tables(run, out_dir / run.name, csv=csv, parquet=parquet)
    if len(runs) > 1:
        figures.append(out_dir / "overlay.png")
        plot_overlay(runs, figures[-1])
    report = write_html_report(out_dir / "report.html", "VBS run analysis: " + ", ".join(
        r.name for r in runs), figures, metrics) if html else None
    return {"metrics": metrics, "figures": figures, "out": out_dir, "report": report}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vbs_bringup.analyze", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="bag folders, .mcap files or run folders")
    ap.add_argument("--out", help="output folder (default: analysis/ next to the first bag)")
    ap.add_argument("--csv", action="store_true", help="also export every topic as CSV")
    ap.add_argument("--parquet", action="store_true", help="also export every topic as Parquet")
    ap.add_argument("--html", action=argparse.BooleanOptionalAction, default=True,
                    help="write report.html (default: yes)")
    ap.add_argument("--tolerance-m", type=float, default=None,
                    help="[m] arrival/hold band (default: leg_metrics' own)")
    ap.add_argument("--recover", action="store_true",
                    help="read the completed chunks of truncated bags")
    args = ap.parse_args(argv)
    try:
        result = analyze(args.bags, args.out, csv=args.csv, parquet=args.parquet,
                         html=args.html, tolerance_m=args.tolerance_m, recover=args.recover)
    except (BagError, ValueError) as exc:
        print(f"analyze: {exc}", file=sys.stderr)
        return 1
    if result["metrics"].empty:
        print("analyze: no mission legs (no controller status or depth setpoint in the bag)")
    else:
        print_metrics(result["metrics"])
    for f in result["figures"]:
        print(f"figure: {f}")
    if result["report"]:
        print(f"report: {result['report']}")
    print(f"metrics: {result['out'] / 'metrics.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
