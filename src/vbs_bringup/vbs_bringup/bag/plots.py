"""Figures of recorded runs (matplotlib, Agg) and an HTML report.

``plot_run`` draws one figure per run: depth & setpoint, heave velocity, ballast mass & net
buoyancy, pump voltage/power & cumulative energy, tank air vs sea pressure, valve states.
``plot_overlay`` compares several runs. Each PNG gets a sidecar ``.json`` describing what was
plotted (panel titles, axis labels, line labels and point counts), which tests and tools can
check without reading pixels.
"""
from __future__ import annotations

import html
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from .analysis import Run, depth_signal, segment_legs  # noqa: E402

PA_PER_KPA = 1e3
J_PER_KJ = 1e3
FIGURE_DPI = 110


def _col(run: Run, key: str, column: str):
    if not run.has(key) or column not in run.series[key]:
        return None
    df = run.series[key]
    return df["t_s"].to_numpy(float), df[column].to_numpy(float)


def _step(ax, xy, label, **kw):
    if xy is not None:
        ax.step(xy[0], xy[1], where="post", label=label, **kw)


def _line(ax, xy, label, scale=1.0, **kw):
    if xy is not None:
        ax.plot(xy[0], xy[1] / scale, label=label, **kw)


def _describe(fig) -> dict:
    axes = []
    for ax in fig.axes:
        lines = [{"label": ln.get_label(), "points": int(len(ln.get_xdata()))}
                 for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        axes.append({"title": ax.get_title(), "xlabel": ax.get_xlabel(),
                     "ylabel": ax.get_ylabel(), "lines": lines})
    return {"axes": axes}


def _save(fig, path: Path) -> dict:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=FIGURE_DPI)
    description = _describe(fig)
    path.with_suffix(".json").write_text(json.dumps(description, indent=1))
    plt.close(fig)
    return description


def plot_run(run: Run, path: str | Path) -> dict:
    """The six-panel figure of one run; returns the description also written as JSON."""
    fig, axes = plt.subplots(6, 1, figsize=(10, 15), sharex=True, constrained_layout=True)
    ax_z, ax_w, ax_m, ax_p, ax_tank, ax_v = axes
    fig.suptitle(f"Run {run.name}")

    t, z, source = depth_signal(run)
    ax_z.plot(t, z, label=f"depth ({source})")
    if run.has("status"):
        _line(ax_z, _col(run, "status", "estimated_depth_m"), "estimated depth", lw=0.8)
        _step(ax_z, _col(run, "status", "setpoint_depth_m"), "setpoint", ls="--", color="k")
    elif run.has("setpoint"):
        _step(ax_z, _col(run, "setpoint", "data"), "setpoint", ls="--", color="k")
    for leg in segment_legs(run):
        ax_z.axvline(leg.t_start_s, color="0.7", lw=0.6)
    ax_z.invert_yaxis()  # depth positive down
    ax_z.set(title="Depth and setpoint", ylabel="depth [m]")

    _line(ax_w, _col(run, "state", "heave_velocity_mps"), "heave velocity (truth)")
    _line(ax_w, _col(run, "status", "estimated_velocity_mps"), "estimated velocity", lw=0.8)
    ax_w.set(title="Heave velocity (+ down)", ylabel="w [m/s]")

    tank_key = "plant_tank" if run.has("plant_tank") else "tank"
    _line(ax_m, _col(run, tank_key, "water_mass_kg"), f"ballast water mass ({tank_key})")
    ax_m.set(title="Ballast mass and net buoyancy", ylabel="ballast water [kg]")
    ax_b = ax_m.twinx()
    _line(ax_b, _col(run, "state", "net_buoyancy_kg"), "net buoyancy dB (eq. 14)", color="C3",
          ls="--")
    ax_b.set_ylabel("net buoyancy dB [kg] (+ heavy)")

    _step(ax_p, _col(run, "pump", "voltage_v"), "pump voltage [V]")
    _line(ax_p, _col(run, "state", "pump_power_w"), "pump power [W]")
    ax_p.set(title="Pump voltage, power and energy", ylabel="voltage [V] / power [W]")
    ax_e = ax_p.twinx()
    _line(ax_e, _col(run, "state", "pump_energy_j"), "cumulative pump energy", J_PER_KJ,
          color="C2")
    ax_e.set_ylabel("energy [kJ]")

    _line(ax_tank, _col(run, tank_key, "air_pressure_pa"), "tank air pressure", PA_PER_KPA)
    _line(ax_tank, _col(run, "state", "sea_pressure_pa"), "sea pressure", PA_PER_KPA)
    ax_tank.set(title="Tank air pressure vs sea pressure", ylabel="absolute pressure [kPa]")

    _step(ax_v, _col(run, "valves", "fill_valve_open"), "fill valve open")
    drain = _col(run, "valves", "drain_valve_open")
    if drain is not None:  # offset so that both are visible
        _step(ax_v, (drain[0], drain[1] + 1.5), "drain valve open (+1.5)")
    ax_v.set(title="Valve states", ylabel="open (1) / closed (0)", xlabel="time [s]")

    for ax in axes:
        ax.grid(True, alpha=0.3)
    for ax, twin in ((ax_m, ax_b), (ax_p, ax_e)):
        handles = ax.get_legend_handles_labels()
        other = twin.get_legend_handles_labels()
        if handles[0] or other[0]:
            ax.legend(handles[0] + other[0], handles[1] + other[1], loc="best", fontsize=8)
    for ax in (ax_z, ax_w, ax_tank, ax_v):
        if ax.get_lines():
            ax.legend(loc="best", fontsize=8)
    return _save(fig, Path(path))


def plot_overlay(runs: list[Run], path: str | Path) -> dict:
    """Depth, ballast mass and pump energy of several runs on common axes."""
    fig, (ax_z, ax_m, ax_e) = plt.subplots(3, 1, figsize=(10, 9), sharex=True,
                                          constrained_layout=True)
    fig.suptitle("Runs compared: " + ", ".join(r.name for r in runs))
    for i, run in enumerate(runs):
        color = f"C{i % 10}"
        t, z, _ = depth_signal(run)
        ax_z.plot(t, z, color=color, label=run.name)
        sp = _col(run, "status", "setpoint_depth_m") or _col(run, "setpoint", "data")
        if sp is not None:
            ax_z.step(sp[0], sp[1], where="post", ls="--", color=color, lw=0.8,
                      label=f"{run.name} setpoint")
        tank_key = "plant_tank" if run.has("plant_tank") else "tank"
        _line(ax_m, _col(run, tank_key, "water_mass_kg"), run.name, color=color)
        _line(ax_e, _col(run, "state", "pump_energy_j"), run.name, J_PER_KJ, color=color)
    ax_z.invert_yaxis()
    ax_z.set(title="Depth and setpoint", ylabel="depth [m]")
    ax_m.set(title="Ballast water mass", ylabel="ballast water [kg]")
    ax_e.set(title="Cumulative pump energy", ylabel="energy [kJ]", xlabel="time [s]")
    for ax in (ax_z, ax_m, ax_e):
        ax.grid(True, alpha=0.3)
        if ax.get_lines():
            ax.legend(loc="best", fontsize=8)
    return _save(fig, Path(path))


def write_html_report(path: str | Path, title: str, figures: list[Path],
                      metrics: pd.DataFrame) -> Path:
    """A self-contained page: the metrics table and the figures (linked relative PNGs)."""
    path = Path(path)
    shown = metrics.drop(columns=[c for c in ("tolerance_m",) if c in metrics], errors="ignore")
    table = shown.to_html(index=False, float_format=lambda v: f"{v:.3f}", na_rep="-",
                          border=0, classes="metrics")
    imgs = "\n".join(
        f'<figure><img src="{html.escape(str(Path(f).relative_to(path.parent)))}" '
        f'alt="{html.escape(Path(f).stem)}"><figcaption>{html.escape(Path(f).stem)}'
        "</figcaption></figure>" for f in figures)
    path.write_text(f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:2em}} table.metrics{{border-collapse:collapse}}
table.metrics td,table.metrics th{{padding:3px 8px;border-bottom:1px solid #ccc;
text-align:right}} img{{max-width:100%}}</style></head>
<body><h1>{html.escape(title)}</h1>
<h2>Per-leg metrics</h2>
{table if len(shown) else "<p>No mission legs found (no setpoint in the bag).</p>"}
<h2>Figures</h2>
{imgs}
</body></html>
""")
    return path
