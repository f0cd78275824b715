"""The design report's figures (PNG): Fig. 2, 3, 5b, 8, 9 of the paper and the plant's
open-loop dive cycles, each ``figN(profile, out) -> [file names]``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from vbs_sim.energy import propeller_energy_j, vbs_energy_j
from vbs_sim.profile import VehicleProfile
from vbs_sim.report_tables import heave_runs
from vbs_sim.tank import boyle_pressure_pa
from vbs_sim.vehicle_range import effective_drag_coefficient, range_m

PA_PER_BAR = 1.0e5


def _plt():
    """matplotlib's pyplot on the file-only Agg backend."""
    import matplotlib  # optional dependency: only the figures need matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # optional dependency: see above
    return plt


def fig2(auv: VehicleProfile, out: Path) -> list[str]:
    plt = _plt()
    d = auv.design
    k = effective_drag_coefficient(auv.surface_density_kgpm3, auv.hull.projected_area_m2,
                                   auv.hull.drag_coefficient)
    u = np.linspace(0.05, 2.0, 400)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for e in d.range_energies_kj:
        a.plot(u, range_m(e * 1e3, u, k), label=f"computed, E = {e:g} kJ")
    a.plot([0.25] * len(d.paper_range_at_025_mps_m), d.paper_range_at_025_mps_m, "kx", ms=8,
           label="paper text at 0.25 m/s")
    a.set(xlabel="forward velocity U [m/s]", ylabel="range R [m]", ylim=(0, 3000),
          title="(a) without hotel load")
    energies = d.range_fig2b_energies_kj or [d.range_hotel_energy_kj]
    for e in energies:
        b.plot(u, range_m(e * 1e3, u, k, d.range_hotel_load_w), label=f"E = {e:g} kJ")
    b.axhline(800.0, color="k", ls=":", lw=1, label="paper: 800 m max with 70 kJ")
    b.set(xlabel="forward velocity U [m/s]", ylabel="range R [m]", ylim=(0, 1000),
          title=f"(b) with hotel load P_h = {d.range_hotel_load_w:g} W (derived)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 2: range vs forward velocity, eq. 1-2 (3.0 m x 0.426 m AUV, "
                 "A_p 1.28 m^2, C_D 0.8)")
    fig.tight_layout()
    fig.savefig(out / "fig2_range.png", dpi=110)
    plt.close(fig)
    return ["fig2_range.png"]


def fig3(auv: VehicleProfile, out: Path) -> list[str]:
    plt = _plt()
    d = auv.design
    k = effective_drag_coefficient(auv.surface_density_kgpm3, auv.hull.projected_area_m2,
                                   auv.hull.drag_coefficient)
    u = np.linspace(0.02, 1.5, 400)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0), sharey=True)
    for ax, e, tag in zip(axes, d.range_energies_kj, "abc", strict=False):
        for ph in d.range_fig3_hotel_loads_w:
            ax.plot(u, range_m(e * 1e3, u, k, ph), label=f"P_h = {ph:g} W")
        ax.set(xlabel="forward velocity U [m/s]", title=f"({tag}) E = {e:g} kJ")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("range R [m]")
    fig.suptitle("Fig. 3: range with hotel load, eq. 1 (hotel loads assumed: not printed)")
    fig.tight_layout()
    fig.savefig(out / "fig3_range_hotel.png", dpi=110)
    plt.close(fig)
    return ["fig3_range_hotel.png"]


def fig5b(p: VehicleProfile, out: Path) -> list[str]:
    plt = _plt()
    d = p.design
    rho = p.surface_density_kgpm3
    pa = p.tank.air_reference_pressure_pa
    m = np.linspace(0.0, 7.0, 500)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for v, lab in ((d.paper_tank_capacity_kg / rho, "V_inner = 7.24 kg / rho (profile)"),
                   (0.0071, "V_inner = 0.0071 m^3 (text)")):
        ax.plot(m, [boyle_pressure_pa(x / rho, v, pa) / PA_PER_BAR for x in m], label=lab)
    ax.plot([d.paper_tank_fill_kg], [d.paper_tank_pressure_pa / PA_PER_BAR], "kx", ms=9,
            label=f"paper: {d.paper_tank_fill_kg} kg -> {d.paper_tank_pressure_pa / 1e5} bar")
    ax.axvline(p.max_water_mass_kg, color="g", ls="--", lw=1,
               label=f"usable limit eta_v = {p.limits.max_fill_fraction}")
    ax.axhline((pa + p.tank.relief_cracking_pressure_pa) / PA_PER_BAR, color="r", ls=":",
               lw=1, label="relief opens (at the surface)")
    ax.set(xlabel="mass of water added [kg]", ylabel="tank air pressure [bar abs]",
           ylim=(0, 25), title="Fig. 5b: pressure rise in the ballast tank (eq. 4)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig5b_tank_pressure.png", dpi=110)
    plt.close(fig)
    return ["fig5b_tank_pressure.png"]


def fig8(p: VehicleProfile, out: Path, runs=None) -> list[str]:
    plt = _plt()
    d = p.design
    db = np.array(d.buoyancy_changes_kg)
    r = heave_runs(p) if runs is None else runs
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for i, x in enumerate(db):
        line, = a.plot(r.t_s, r.velocity_mps[:, i], label=f"computed, dB = {x:g} kg")
        if i < len(d.paper_terminal_velocities_mps):
            a.axhline(d.paper_terminal_velocities_mps[i], color=line.get_color(), ls=":",
                      lw=1)
        b.plot(r.t_s, r.depth_m[:, i], color=line.get_color(), label=f"dB = {x:g} kg")
    a.plot([], [], "k:", lw=1, label="paper terminal velocity")
    a.set(xlabel="time [s]", ylabel="heave velocity w [m/s]", xlim=(0, 20),
          title="(a) open-loop heave velocity")
    for tp in d.paper_arrival_times_s.values():
        b.plot([tp], [d.paper_arrival_depth_m], "kx", ms=8)
    b.plot([], [], "kx", label=f"paper: time to {d.paper_arrival_depth_m:g} m")
    b.axhline(d.paper_arrival_depth_m, color="gray", lw=0.8)
    b.set(xlabel="time [s]", ylabel="depth [m] (down)", xlim=(0, 140),
          title="(b) depth")
    b.invert_yaxis()
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 8: standalone VBS, eq. 17-18, Table 2 (RK4, dt = 0.01 s)")
    fig.tight_layout()
    fig.savefig(out / "fig8_heave.png", dpi=110)
    plt.close(fig)
    return ["fig8_heave.png"]


def fig9(p: VehicleProfile, out: Path) -> list[str]:
    plt = _plt()
    d = p.design
    g, rho = p.sea.gravity_mps2, p.surface_density_kgpm3
    h = np.linspace(0.0, p.limits.rated_depth_m, 200)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for x in d.buoyancy_changes_kg:
        a.plot(h, vbs_energy_j(x, h, g), label=f"dB = {x:g} kg")
    a.set(xlabel="operating depth H_op [m]", ylabel="energy E [J]",
          title="(a) with the VBS, eq. 19")
    for w in d.paper_terminal_velocities_mps:
        b.plot(h, propeller_energy_j(w, h, rho, p.hull.drag_coefficient,
                                     p.hull.projected_area_m2, d.propeller_efficiency,
                                     d.propeller_no_load_energy_j), label=f"w = {w:g} m/s")
    b.set(xlabel="operating depth H_op [m]",
          title=f"(b) with a propeller, eq. 20 (E_0 = {d.propeller_no_load_energy_j:g} J, "
                f"eta = {d.propeller_efficiency:g})")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 9: energy vs operating depth, standalone VBS")
    fig.tight_layout()
    fig.savefig(out / "fig9_energy.png", dpi=110)
    plt.close(fig)
    return ["fig9_energy.png"]


def fig_plant_cycle(runs: list[dict], p: VehicleProfile, out: Path) -> list[str]:
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for r in runs:
        if r["flow_fraction_at_shutoff"] != p.pump.flow_fraction_at_shutoff:
            continue                                   # plot the profile's pump curve only
        lg = r["log"]
        lab = (f"drain from {r['drain_start_depth_m']:g} m, "
               f"Q/Q_free at 6.8 bar = {r['flow_fraction_at_shutoff']:g}")
        axes[0].plot(lg["t"], lg["z"], label=lab)
        axes[1].plot(lg["t"], lg["m"], label=lab)
        axes[2].plot(lg["t"], lg["p_tank"] / PA_PER_BAR, label=lab)
    axes[0].axhline(p.limits.rated_depth_m, color="r", ls=":", lw=1, label="rated 60 m")
    axes[0].invert_yaxis()
    axes[0].set_ylabel("depth of hull top [m]")
    axes[1].axhline(p.neutral_water_mass_kg, color="gray", ls=":", lw=1, label="neutral")
    axes[1].set_ylabel("water in tank [kg]")
    axes[2].set(ylabel="tank air pressure [bar]", xlabel="time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Plant: open-loop dive cycles (12 V pumps, pump curve, Boyle cushion)")
    fig.tight_layout()
    fig.savefig(out / "plant_cycles.png", dpi=110)
    plt.close(fig)
    return ["plant_cycles.png"]
