"""The design report's tables: each recomputes a table or figure's numbers of the paper.

Every ``Table`` has "paper" next to "computed" columns, a note where the printed number does
not follow from the paper's own equations, and renders as Markdown, CSV and JSON
(``vbs_sim.report`` writes them; ``vbs_sim.report_figures`` plots from the same runs).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vbs_sim.added_mass import ellipsoid_added_mass_kg, lamb_k_factors
from vbs_sim.batch import BatchParams, simulate_dives
from vbs_sim.buckling import critical_depth_m, critical_pressure_pa, membrane_stress_pa
from vbs_sim.energy import propeller_energy_j, saving_fraction, vbs_energy_j
from vbs_sim.heave import (
    HeaveParams,
    exact_time_to_depth_s,
    terminal_velocity_mps,
    time_constant_s,
)
from vbs_sim.level import water_volume_from_level_m3
from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import VehicleProfile, load_profile
from vbs_sim.pump import LPM_PER_M3PS, pump_model
from vbs_sim.sensors import PressureTransducer, depth_per_count_m
from vbs_sim.stability import centre_of_gravity_m
from vbs_sim.tank import boyle_pressure_pa, inner_volume_for_buoyancy_m3
from vbs_sim.vehicle_range import (
    effective_drag_coefficient,
    k_edc_from_range,
    max_range_m,
    optimal_velocity_mps,
    range_m,
)


@dataclass
class Table:
    name: str
    title: str
    columns: list[str]
    rows: list[list] = field(default_factory=list)
    note: str = ""

    def add(self, *row) -> None:
        self.rows.append(list(row))

    def markdown(self) -> str:
        def fmt(v):
            if isinstance(v, float):
                if math.isnan(v):
                    return "-"
                return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.4e}"
            return str(v)
        out = [f"**{self.title}** (`{self.name}.csv`)", "",
               "| " + " | ".join(self.columns) + " |",
               "|" + "---|" * len(self.columns)]
        out += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in self.rows]
        if self.note:
            out += ["", self.note]
        return "\n".join(out)

    def write_csv(self, folder: Path) -> None:
        with open(folder / f"{self.name}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            w.writerows(self.rows)

    def as_json(self) -> dict:
        return {"title": self.title, "note": self.note,
                "rows": [dict(zip(self.columns, r, strict=True)) for r in self.rows]}


def pct(computed: float, paper: float) -> float:
    return 100.0 * (computed - paper) / paper


def table1(p: VehicleProfile) -> Table:
    t = Table("table1_buckling", "Table 1: critical buckling pressure, eq. 5 "
              f"(t = {p.tank.shell_thickness_m} m, R_m = {p.tank.shell_mean_radius_m} m)",
              ["material", "E_m [GPa]", "nu", "paper P_cr [MPa]", "computed P_cr [MPa]",
               "computed vs paper [%]", "P_cr depth [m]", "sigma at 60 m [MPa]", "yield [MPa]"])
    g, rho = p.sea.gravity_mps2, p.surface_density_kgpm3
    for m in p.design.materials:
        pc = critical_pressure_pa(m.elastic_modulus_pa, m.poisson_ratio,
                                  p.tank.shell_thickness_m, p.tank.shell_mean_radius_m)
        sigma = membrane_stress_pa(rho * g * p.limits.rated_depth_m, p.tank.shell_thickness_m,
                                   p.tank.shell_mean_radius_m)
        t.add(m.name, m.elastic_modulus_pa / 1e9, m.poisson_ratio,
              m.paper_critical_pressure_pa / 1e6, pc / 1e6,
              pct(pc, m.paper_critical_pressure_pa), critical_depth_m(pc, rho, g),
              sigma / 1e6, m.compressive_yield_pa / 1e6)
    t.note = ("All four reproduce to the printed 0.1 MPa. Eq. 5 is the classical (perfect "
              "sphere) value; real shells buckle at 0.2-0.7 of it, still far beyond the 0.6 MPa "
              "at 60 m. The membrane stress at 60 m is 2 % of the GFRP yield.")
    return t


def heave_runs(p: VehicleProfile, t_end_s: float = 160.0, dt_s: float = 0.01):
    """Fig. 8 / Table 2 dives from rest at 0 m (submerged, Table 2's m), batch RK4."""
    db = np.array(p.design.buoyancy_changes_kg)
    return simulate_dives(BatchParams.from_profile(p, db, surface=False), t_end_s, dt_s,
                          record_every=10)


def table2(p: VehicleProfile, batch=None) -> tuple[Table, dict]:
    hp = HeaveParams.from_profile(p)
    d = p.design
    depth = d.paper_arrival_depth_m
    db = np.array(d.buoyancy_changes_kg)
    batch = heave_runs(p) if batch is None else batch
    t_batch = batch.time_to_depth_s(depth)
    t = Table("table2_heave", "Table 2 results: terminal velocity and time to "
              f"{depth:g} m (eq. 17-18, m = {p.neutral_mass_kg:.2f} kg, m_a = "
              f"{p.added_mass_kg} kg)",
              ["dB [kg]", "paper w_t [m/s]", "computed w_t [m/s]", "computed vs paper [%]", "tau [s]",
               f"paper t({depth:g} m) [s]", "computed exact [s]", "computed RK4 [s]",
               "computed vs paper [%]"])
    vals = {}
    for i, x in enumerate(db):
        w = terminal_velocity_mps(float(x), hp)
        te = exact_time_to_depth_s(depth, float(x), hp)
        wp = d.paper_terminal_velocities_mps[i] if i < len(d.paper_terminal_velocities_mps) \
            else float("nan")
        tp = d.paper_arrival_times_s.get(f"{x:.1f}", float("nan"))
        t.add(float(x), wp, w, pct(w, wp), time_constant_s(float(x), hp), tp, te,
              float(t_batch[i]), pct(te, tp) if not math.isnan(tp) else float("nan"))
        vals[float(x)] = (w, te)
    w2 = vals[2.0][0]
    t.note = (f"The 2 kg terminal velocity does not follow from eq. 17 and Table 2: "
              f"sqrt(2 dB g / (C_D rho A_p)) = {w2:.3f} m/s, the paper prints 0.71 m/s "
              f"({pct(0.71, w2):+.1f} %); 0.71/0.49 = 1.45 is not sqrt(2) = 1.41, so no "
              f"single drag law yields all three printed values. The paper's 85 s is what "
              f"0.71 m/s gives (60/0.71 + tau ln 2 = "
              f"{60 / 0.71 + time_constant_s(2.0, hp) * math.log(2):.1f} s); eq. 17-18 give "
              f"{vals[2.0][1]:.1f} s. With the plant's real inertia (m = m_dry + water = "
              f"28.65 kg instead of Table 2's 26.65 kg) the times change by < 0.1 s.")
    return t, vals


def tank_table(p: VehicleProfile) -> Table:
    d = p.design
    rho = p.surface_density_kgpm3
    pa = p.tank.air_reference_pressure_pa
    t = Table("tank_pressure", f"Fig. 5b: air pressure after {d.paper_tank_fill_kg} kg in the "
              f"{d.paper_tank_capacity_kg} kg tank (eq. 4)",
              ["case", "V_inner [m^3]", "P_a [bar]", "paper P_2 [bar]", "computed P_2 [bar]",
               "computed vs paper [%]"])
    cases = [("V_inner = 7.24 kg / rho (profile)", d.paper_tank_capacity_kg / rho, pa),
             ("V_inner = 0.0071 m^3 (text)", 0.0071, pa),
             ("V_inner = 7.24 kg / rho, P_a = 1.01 bar", d.paper_tank_capacity_kg / rho, 1.01e5)]
    for name, v, p_a in cases:
        p2 = boyle_pressure_pa(d.paper_tank_fill_kg / rho, v, p_a)
        t.add(name, v, p_a / 1e5, d.paper_tank_pressure_pa / 1e5, p2 / 1e5,
              pct(p2, d.paper_tank_pressure_pa))
    t.note = ("The printed 3.77 bar follows from the 7.24 kg capacity (V_inner = 0.00706 m^3) "
              "with P_a = 1.01 bar; the text's rounded 0.0071 m^3 gives 3.73 bar. The profile "
              "uses V_inner = 7.24/1025 m^3 and the standard atmosphere (3.78 bar, +0.3 %).")
    return t


def tank_sizing_table(p: VehicleProfile) -> Table:
    rho = p.surface_density_kgpm3
    t = Table("design_summary", "Design values of the standalone VBS (eq. 3, 6-7, 12; "
              "added mass; sensor)", ["quantity", "paper", "computed", "unit", "note"])
    eta = p.tank.volumetric_efficiency
    t.add("V_inner for dB = 5 kg, eq. 3", 0.0071, inner_volume_for_buoyancy_m3(5.0, eta, rho),
          "m^3", f"eta_v = {eta} (= 5/7.24: the paper does not print eta_v)")
    t.add("usable water mass eta_v V_inner rho", 5.0, p.max_water_mass_kg, "kg",
          "the paper's '5 kg' / '+-dB = 5 kg' buoyancy capacity")
    t.add("neutral water mass rho V_di - m_dry", float("nan"), p.neutral_water_mass_kg, "kg",
          f"dB range {-p.neutral_water_mass_kg:.2f} .. "
          f"{p.max_water_mass_kg - p.neutral_water_mass_kg:+.2f} kg (design choice)")
    r_in = p.tank.shell_mean_radius_m - p.tank.shell_thickness_m / 2
    t.add("hemisphere inner volume 2/3 pi R^3", 0.0071, 2 / 3 * math.pi * r_in ** 3, "m^3",
          f"R = R_m - t/2 = {r_in:.3f} m: the disk/fittings take the rest")
    lv = p.design.level_sensor
    if lv is not None:
        t.add("water volume at level 0.10 m, eq. 6-7", float("nan"),
              water_volume_from_level_m3(0.10, lv), "m^3",
              "eq. 6 with the dimensionally corrected (2 R_t h_0 - h_0^2) term")
    k1, k2 = lamb_k_factors(p.hull.ellipsoid_length_m, p.hull.ellipsoid_diameter_m)
    ma_ax = ellipsoid_added_mass_kg(p.hull.ellipsoid_length_m, p.hull.ellipsoid_diameter_m,
                                    rho, axial=True)
    ma_tr = ellipsoid_added_mass_kg(p.hull.ellipsoid_length_m, p.hull.ellipsoid_diameter_m,
                                    rho, axial=False)
    t.add("added mass, prolate ellipsoid, axial (k1)", 11.2, ma_ax, "kg",
          f"k1 = {k1:.3f}, L = {p.hull.ellipsoid_length_m} m, D = "
          f"{p.hull.ellipsoid_diameter_m} m; {pct(ma_ax, 11.2):+.1f} % vs Table 2")
    t.add("added mass, prolate ellipsoid, transverse (k2)", 11.2, ma_tr, "kg",
          f"k2 = {k2:.3f}: not the heave case of a body moving along its axis")
    t.add("added mass, sphere of V_di (k = 1/2)", 11.2, 0.5 * rho * p.hull.displaced_volume_m3,
          "kg", "upper bound for a near-spherical body")
    z_cg = centre_of_gravity_m(p.design.stability_components)
    t.add("z_CG below the geometric centre, eq. 12", p.design.paper_cg_below_centre_m, z_cg,
          "m", "component masses ASSUMED (the paper lists none): checks eq. 12 only")
    dpc = depth_per_count_m(p.sensor.adc.vref_v, p.sensor.adc.eq9_counts_max,
                            p.sensor.transducer.slope_mpa_per_v, rho, p.sea.gravity_mps2)
    t.add("depth per ADC count, eq. 9-11", 0.19, dpc, "m",
          "5/1023 V x 0.4 MPa/V / (rho g)")
    tr = PressureTransducer.from_profile(p)
    v60 = tr.ideal_voltage_v(p.sea.atmospheric_pressure_pa + rho * p.sea.gravity_mps2 * 60.0)
    t.add("transducer output at 60 m", float("nan"), v60, "V",
          f"V_offset = {p.sensor.transducer.offset_v} V (assumed 0.5-4.5 V part)")
    t.add("eq. 9 scale error (1023 vs ATmega 1024)", float("nan"), 100.0 / 1023.0, "%",
          f"{60.0 / 1023.0:.3f} m at 60 m, on top of the floor quantisation (<= 1 count)")
    return t


def pump_table(p: VehicleProfile) -> Table:
    pump = pump_model(p)
    rho, g = p.surface_density_kgpm3, p.sea.gravity_mps2
    p_atm = p.sea.atmospheric_pressure_pa
    t = Table("pump_at_depth", "Pump curve at depth (12 V; tank sealed empty at P_a, "
              "holding the neutral 2.5 kg: air pressure from eq. 4)",
              ["depth [m]", "sea p [bar]", "tank p [bar]", "fill flow [L/min]",
               "drain flow [L/min]", "drain power [W]", "drain current [A]"])
    p_tank = boyle_pressure_pa(p.neutral_water_mass_kg / rho, p.tank.inner_volume_m3, p_atm)
    for z in (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0):
        ps = p_atm + rho * g * z
        qf = pump.flow_m3ps(12.0, p_tank - ps)
        qd = pump.flow_m3ps(12.0, ps - p_tank)
        t.add(z, ps / 1e5, p_tank / 1e5, qf * LPM_PER_M3PS, qd * LPM_PER_M3PS,
              pump.electrical_power_w(12.0, qd, ps - p_tank),
              pump.current_a(12.0, qd, ps - p_tank))
    t.note = ("Pump curve: linear droop to "
              f"{100 * p.pump.flow_fraction_at_shutoff:.0f} % of the free flow at the 6.8 bar "
              "pressure switch, zero above (assumed shape). At 60 m a tank at P_a leaves "
              f"{(p_atm + rho * g * 60 - p_atm) / 1e5:.2f} bar < 6.8 bar: the paper's 60 m "
              "rating is where draining an air-at-P_a tank still works. Filling at depth "
              "is helped by the sea (passive inflow through the open fill valve exceeds the "
              "pump curve once p_sea > p_tank); draining at 60 m works against "
              f"{(p_atm + rho * g * 60 - p_tank) / 1e5:.2f} bar and gets "
              f"{pump.flow_m3ps(12.0, p_atm + rho * g * 60 - p_tank) * LPM_PER_M3PS:.2f} L/min "
              "of the 4.5 L/min.")
    return t


def energy_table(p: VehicleProfile, w_computed: dict) -> Table:
    d = p.design
    g, rho = p.sea.gravity_mps2, p.surface_density_kgpm3
    h = p.limits.rated_depth_m
    t = Table("energy_60m", f"Fig. 9: energy per depth change to {h:g} m, eq. 19 vs eq. 20 "
              f"(E_0 = {d.propeller_no_load_energy_j} J, eta = {d.propeller_efficiency})",
              ["dB [kg]", "w [m/s]", "w source", "E_VBS eq.19 [J]", "E_prop eq.20 [J]",
               "computed saving [%]", "paper saving [%]"])
    for i, x in enumerate(d.buoyancy_changes_kg):
        for w, src in ((d.paper_terminal_velocities_mps[i], "paper"),
                       (w_computed[x][0], "computed")):
            ev = float(vbs_energy_j(x, h, g))
            ep = float(propeller_energy_j(w, h, rho, p.hull.drag_coefficient,
                                          p.hull.projected_area_m2, d.propeller_efficiency,
                                          d.propeller_no_load_energy_j))
            t.add(x, w, src, ev, ep, 100 * float(saving_fraction(ev, ep)),
                  20.0 if x == 2.0 else float("nan"))
    t.note = ("With 2 kg at 60 m the saving is 22.2 % at the computed 0.699 m/s and 24.5 % at "
              "the printed 0.71 m/s: 'around 20 %' holds. The paper adds that the saving grows "
              "with depth; it does not: at terminal velocity eq. 20's drag term is exactly "
              "dB g H / eta, so the saving 1 - 1/(1/eta + E_0/(dB g H)) FALLS with depth "
              "towards 1 - eta = 20 % (it stays above 20 %).")
    return t


def range_table(auv: VehicleProfile) -> Table:
    d = auv.design
    k = effective_drag_coefficient(auv.surface_density_kgpm3, auv.hull.projected_area_m2,
                                   auv.hull.drag_coefficient)
    t = Table("range_fig2", f"Fig. 2a: range at 0.25 m/s without hotel load (eq. 1-2, K_edc = "
              f"{k:.1f} W s^3/m^3)", ["E [kJ]", "paper R [m]", "computed R [m]", "computed vs paper [%]",
                                      "K_edc implied by paper [W s^3/m^3]"])
    for e, r_p in zip(d.range_energies_kj, d.paper_range_at_025_mps_m, strict=False):
        r = float(range_m(e * 1e3, 0.25, k))
        t.add(e, r_p, r, pct(r, r_p), k_edc_from_range(e * 1e3, 0.25, r_p))
    ph = d.range_hotel_load_w
    t.add(d.range_hotel_energy_kj, 800.0, max_range_m(d.range_hotel_energy_kj * 1e3, k, ph),
          float("nan"), float("nan"))
    t.note = (f"The printed 560/740/930 m are 22 % above eq. 1-2 with the paper's A_p = 1.28 "
              f"m^2; they imply K_edc ~ 430 (A_p ~ 1.05 m^2, close to the ellipse pi/4 L D = "
              f"1.00 m^2). Hotel load: not printed; {ph} W makes the 70 kJ peak range 800 m "
              f"(last row, at U* = {optimal_velocity_mps(k, ph):.3f} m/s) and gives "
              f"{float(range_m(70e3, 0.8, k, ph)):.0f} m at 0.8 m/s, matching the text's "
              "'> 200 m needs > 70 kJ above 0.8 m/s'. The text's 'no hotel load, > 200 m needs "
              f"> 25 kJ above 0.4 m/s' does not hold: 25 kJ gives "
              f"{float(range_m(25e3, 0.4, k)):.0f} m at 0.4 m/s (200 m at "
              f"{math.sqrt(25e3 / (k * 200)):.2f} m/s).")
    return t


def plant_cycle(p: VehicleProfile, drain_start_depth_m: float, dt: float = 0.05,
                t_max_s: float = 600.0) -> dict:
    """Open-loop cycle with the plant: fill +2 kg at the surface, sink, start draining at
    ``drain_start_depth_m`` until -2 kg, rise. Returns metrics and the time series."""
    plant = Plant(p, seed=0)
    n0 = p.neutral_water_mass_kg
    fill = ActuatorCommand(p.pump.nominal_voltage_v, +1, True, False)
    drain = ActuatorCommand(p.pump.nominal_voltage_v, -1, False, True)
    idle = ActuatorCommand()
    log = {"t": [], "z": [], "w": [], "m": [], "p_tank": []}
    phase, e_fill, e_drain_start, e_drain, t_surface = "fill", 0.0, 0.0, float("nan"), None
    while plant.state.t_s < t_max_s:
        s = plant.state
        if phase == "fill" and s.water_mass_kg >= n0 + 2.0:
            phase, e_fill = "sink", s.pump_energy_j
        elif phase == "sink" and s.depth_m >= drain_start_depth_m:
            phase, e_drain_start = "drain", s.pump_energy_j
        elif phase == "drain" and s.water_mass_kg <= n0 - 2.0:
            phase, e_drain = "rise", s.pump_energy_j - e_drain_start
        elif phase == "rise" and s.on_surface:
            t_surface = s.t_s
            break
        s = plant.step(dt, {"fill": fill, "drain": drain}.get(phase, idle))
        for k, v in (("t", s.t_s), ("z", s.depth_m), ("w", s.heave_velocity_mps),
                     ("m", s.water_mass_kg), ("p_tank", s.tank_air_pressure_pa)):
            log[k].append(v)
    z = np.array(log["z"])
    return {"drain_start_depth_m": drain_start_depth_m, "max_depth_m": float(z.max()),
            "fill_energy_j": e_fill, "drain_energy_j": e_drain,
            "valve_energy_j": plant.state.valve_energy_j,
            "surfaced_s": float("nan") if t_surface is None else t_surface,
            "final_phase": phase, "log": {k: np.array(v) for k, v in log.items()}}


def plant_cycle_table(p: VehicleProfile, starts: tuple[float, ...] = (30.0, 45.0, 58.0),
                      shutoff_fractions: tuple[float, ...] = (0.0, 0.5)
                      ) -> tuple[Table, list[dict]]:
    """Dive cycles for each drain start depth and pump-curve shape (sensitivity)."""
    g = p.sea.gravity_mps2
    runs = []
    for f in shutoff_fractions:
        pf = p if f == p.pump.flow_fraction_at_shutoff else load_profile(
            p.source_path, overrides={"pump.flow_fraction_at_shutoff": f})
        for z in starts:
            r = plant_cycle(pf, z)
            r["flow_fraction_at_shutoff"] = f
            runs.append(r)
    t = Table("plant_cycle", "Plant: open-loop dive cycles (fill +2 kg at the surface at 12 V, "
              "sink, drain 4 kg from a start depth, rise), for two pump-curve shapes",
              ["Q/Q_free at 6.8 bar", "drain start [m]", "max depth [m]", "surfaced at [s]",
               "fill pump [J]", "drain pump [J]", "eq. 19, 4 kg at max depth [J]",
               "valve coils [J]", "outcome"])
    for r in runs:
        ok = not math.isnan(r["surfaced_s"])
        t.add(r["flow_fraction_at_shutoff"], r["drain_start_depth_m"], r["max_depth_m"],
              r["surfaced_s"], r["fill_energy_j"], r["drain_energy_j"],
              float(vbs_energy_j(4.0, r["max_depth_m"], g)), r["valve_energy_j"],
              "surfaced" if ok else f"lost ({r['final_phase']})")
    pump = pump_model(p)
    rho = p.surface_density_kgpm3
    p_full = boyle_pressure_pa((p.neutral_water_mass_kg + 2.0) / rho, p.tank.inner_volume_m3,
                               p.tank.air_reference_pressure_pa)
    z_stall = (p_full + pump.shutoff_pressure_pa - p.sea.atmospheric_pressure_pa) / (rho * g)
    t.note = (f"A heavy (+2 kg) hull keeps sinking at ~0.7 m/s while the drain pump slows with "
              f"depth; with {p.neutral_water_mass_kg + 2.0:g} kg in the tank "
              f"({p_full / 1e5:.2f} bar) the drain stops at the 6.8 bar pressure switch below "
              f"{z_stall:.0f} m, so draining must start well before the 60 m rating (the "
              "controller's job). How early depends on the pump curve, which the paper does not "
              "give: the profile's default (linear to zero at 6.8 bar) is the conservative "
              "case. Eq. 19 is the ideal hydraulic work; the assumed pump model (no-load "
              f"{p.pump.no_load_current_a} A, hydraulic efficiency "
              f"{p.pump.hydraulic_efficiency}) makes the electrical energy several times "
              "larger, and the normally-closed valve coils held open add hundreds of J: eq. 19 "
              "vs eq. 20 is a lower bound on the VBS energy, not a measured saving.")
    return t, runs
