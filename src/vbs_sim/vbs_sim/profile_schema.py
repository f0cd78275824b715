"""The schema of a vehicle profile: every typed section as a frozen dataclass.

Each field is declared once, here, with ``vbs_sim.parameters.param()`` (the one helper of
every parameter in the workspace): its default (``REQUIRED``: none), unit, allowed range
(closed, or open at the low end) or choices, and a description. ``profile_validation``
builds these dataclasses from YAML and checks every value against its field; ``profile``
loads the file.
The physics modules (``seawater``, ``added_mass``, ``tank``, ...) take these sections, so
they import this module and never ``profile`` (no import cycle).
"""
from __future__ import annotations

from dataclasses import dataclass

from vbs_sim.parameters import REQUIRED, ParameterError, param


class ProfileError(ParameterError):
    """A profile value is missing, of the wrong type, or out of its allowed range."""


@dataclass(frozen=True, kw_only=True)
class HullParams:
    """Body of the vehicle in heave (eq. 13-18)."""
    displaced_volume_m3: float = param(REQUIRED, "m^3", 0.0, 50.0,
                                       doc="V_di, displaced volume fully submerged", lo_open=True)
    dry_mass_kg: float = param(REQUIRED, "kg", 0.0, 50000.0, doc="mass without ballast water",
                               lo_open=True)
    projected_area_m2: float = param(REQUIRED, "m^2", 0.0, 100.0, doc="A_p, eq. 2/13",
                                     lo_open=True)
    drag_coefficient: float = param(REQUIRED, "-", 0.0, 5.0, doc="C_D, eq. 2/13", lo_open=True)
    added_mass_kg: float | None = param(None, "kg", 0.0, 50000.0,
                                        doc="m_a; null: Lamb/Fossen prolate ellipsoid value")
    ellipsoid_length_m: float = param(REQUIRED, "m", 0.0, 100.0,
                                      doc="equivalent prolate ellipsoid length 2a", lo_open=True)
    ellipsoid_diameter_m: float = param(REQUIRED, "m", 0.0, 100.0,
                                        doc="equivalent prolate ellipsoid diameter 2b",
                                        lo_open=True)
    axis_orientation: str = param(REQUIRED, "-",
                                  doc="ellipsoid axis vertical: heave is axial motion",
                                  choices=("vertical", "horizontal"))
    awash_tolerance_m: float = param(0.01, "m", 0.0, 1.0,
                                     doc="on_surface when the top is shallower than this")
    surface_damping_ratio: float = param(0.1, "-", 0.0, 2.0,
                                         doc="heave damping ratio while piercing the surface "
                                             "(wave radiation, not in eq. 13)")


@dataclass(frozen=True, kw_only=True)
class TankParams:
    """Ballast tank and its air cushion (eq. 3-4)."""
    inner_volume_m3: float = param(REQUIRED, "m^3", 0.0, 10.0, doc="V_inner", lo_open=True)
    volumetric_efficiency: float = param(REQUIRED, "-", 0.0, 1.0,
                                         doc="eta_v, usable fill fraction (eq. 3)", lo_open=True)
    initial_water_mass_kg: float | None = param(None, "kg", 0.0, 10000.0,
                                                doc="null: the neutral water mass")
    air_reference_pressure_pa: float = param(REQUIRED, "Pa", 0.0, 1.0e8,
                                             doc="P_a: air pressure when the tank was sealed",
                                             lo_open=True)
    air_reference_water_volume_m3: float = param(0.0, "m^3", 0.0, 10.0,
                                                 doc="water volume when the tank was sealed")
    polytropic_index: float = param(1.0, "-", 1.0, 1.4,
                                    doc="n in p V^n = const; 1 = isothermal Boyle (eq. 4)")
    relief_cracking_pressure_pa: float = param(REQUIRED, "Pa", 0.0, 1.0e8,
                                               doc="relief opens at p_tank - p_sea above this",
                                               lo_open=True)
    min_air_volume_fraction: float = param(1.0e-4, "-", 0.0, 0.1,
                                           doc="numerical floor of the air volume", lo_open=True)
    shell_mean_radius_m: float = param(REQUIRED, "m", 0.0, 10.0, doc="R_m (eq. 5)", lo_open=True)
    shell_thickness_m: float = param(REQUIRED, "m", 0.0, 1.0, doc="t (eq. 5)", lo_open=True)
    shell_material: str = param(REQUIRED, "-", doc="name of a design.materials entry")


@dataclass(frozen=True, kw_only=True)
class PumpParams:
    """Diaphragm positive-displacement pump (one per path, identical)."""
    rated_flow_lpm: float = param(REQUIRED, "L/min", 0.0, 1000.0,
                                  doc="free flow at the nominal voltage", lo_open=True)
    nominal_voltage_v: float = param(REQUIRED, "V", 0.0, 100.0, lo_open=True)
    min_voltage_v: float = param(REQUIRED, "V", 0.0, 100.0, doc="below: pump stalls", lo_open=True)
    max_voltage_v: float = param(REQUIRED, "V", 0.0, 100.0, doc="above: clipped", lo_open=True)
    shutoff_pressure_pa: float = param(REQUIRED, "Pa", 0.0, 1.0e8,
                                       doc="pressure switch: no flow at or above this dp",
                                       lo_open=True)
    flow_fraction_at_shutoff: float = param(0.0, "-", 0.0, 1.0,
                                            doc="Q / Q_free just below the shut-off "
                                                "(0: linear curve to zero)")
    no_load_current_a: float = param(REQUIRED, "A", 0.0, 100.0,
                                     doc="current at zero hydraulic load")
    hydraulic_efficiency: float = param(REQUIRED, "-", 0.0, 1.0,
                                        doc="hydraulic power / (electrical - no-load)",
                                        lo_open=True)


@dataclass(frozen=True, kw_only=True)
class ValveParams:
    """Normally-closed solenoid valves on the fill and drain paths."""
    orifice_diameter_m: float = param(REQUIRED, "m", 0.0, 0.1,
                                      doc="effective orifice of a valve path (passive flow)",
                                      lo_open=True)
    discharge_coefficient: float = param(REQUIRED, "-", 0.0, 1.0, lo_open=True)
    laminar_transition_pa: float = param(REQUIRED, "Pa", 0.0, 1.0e5,
                                         doc="below this the orifice flow is linear in dp",
                                         lo_open=True)
    coil_power_w: float = param(REQUIRED, "W", 0.0, 100.0,
                                doc="electrical power of one open valve")


@dataclass(frozen=True, kw_only=True)
class SeaParams:
    """Sea water and the environment."""
    density_model: str = param("constant", "-", choices=("constant", "gsw"))
    density_kgpm3: float = param(REQUIRED, "kg/m^3", 900.0, 1100.0, doc="rho_f (constant model)")
    gravity_mps2: float = param(REQUIRED, "m/s^2", 9.7, 9.9, doc="g")
    atmospheric_pressure_pa: float = param(REQUIRED, "Pa", 5.0e4, 1.5e5)
    floor_depth_m: float | None = param(None, "m", 0.0, 12000.0,
                                        doc="sea floor depth; null: no floor", lo_open=True)
    practical_salinity_psu: float = param(35.0, "PSU", 0.0, 42.0, doc="gsw model")
    temperature_c: float = param(15.0, "degC", -2.0, 40.0, doc="gsw model (in situ)")
    latitude_deg: float = param(0.0, "deg", -90.0, 90.0, doc="gsw model")
    longitude_deg: float = param(0.0, "deg", -180.0, 360.0, doc="gsw model")
    table_max_depth_m: float = param(200.0, "m", 1.0, 12000.0, doc="gsw model: depth table extent")
    table_step_m: float = param(0.5, "m", 0.01, 100.0, doc="gsw model: table step")


@dataclass(frozen=True, kw_only=True)
class TransducerParams:
    """Pressure transducer (eq. 10): V = V_offset + P_gauge[MPa] / slope."""
    slope_mpa_per_v: float = param(REQUIRED, "MPa/V", 0.0, 100.0, lo_open=True)
    offset_v: float = param(REQUIRED, "V", 0.0, 5.0, doc="V_offset at zero gauge pressure")
    noise_std_v: float = param(0.0, "V", 0.0, 1.0, doc="white noise on the output")
    supply_v: float = param(REQUIRED, "V", 0.0, 30.0, doc="output clipped to [0, supply]",
                            lo_open=True)


@dataclass(frozen=True, kw_only=True)
class AdcParams:
    """Uno ADC (eq. 8-9)."""
    bits: int = param(REQUIRED, "bit", 1, 24)
    vref_v: float = param(REQUIRED, "V", 0.0, 30.0, lo_open=True)
    eq9_counts_max: int = param(REQUIRED, "count", 1, 2 ** 24,
                                doc="denominator of eq. 9 (paper: 1023)")
    oversample: int = param(1, "-", 1, 4096, doc="samples averaged per reading")


@dataclass(frozen=True, kw_only=True)
class FlowSensorParams:
    """Hall-effect turbine flow sensor."""
    pulses_per_litre: float = param(REQUIRED, "1/L", 0.0, 1.0e6, lo_open=True)
    min_flow_lpm: float = param(0.0, "L/min", 0.0, 100.0, doc="below this the rotor does not turn")


@dataclass(frozen=True, kw_only=True)
class SensorParams:
    transducer: TransducerParams
    adc: AdcParams
    flow: FlowSensorParams


@dataclass(frozen=True, kw_only=True)
class LimitsParams:
    """Operating limits (vbs_sim.limits.VehicleLimits: the driver's interlocks, the
    controller's model; the report)."""
    rated_depth_m: float = param(REQUIRED, "m", 0.0, 12000.0, lo_open=True)
    pump_max_pressure_pa: float = param(REQUIRED, "Pa", 0.0, 1.0e8, lo_open=True)
    max_fill_fraction: float = param(REQUIRED, "-", 0.0, 1.0, lo_open=True)
    min_fill_fraction: float = param(0.0, "-", 0.0, 1.0)
    sensor_max_depth_m: float = param(REQUIRED, "m", 0.0, 12000.0, lo_open=True)
    # the Uno firmware's own depth guard (vbs_sim.uno_guard -> vbs_uno.guard.GuardConfig)
    guard_fill_floor_depth_m: float = param(
        60.5, "m", 0.0, 12000.0, lo_open=True,
        doc="firmware refuses fill commands at or below this depth")
    guard_warning_depth_m: float = param(61.0, "m", 0.0, 12000.0, lo_open=True,
                                         doc="firmware guard WARNING past this depth")
    guard_critical_depth_m: float = param(
        62.0, "m", 0.0, 12000.0, lo_open=True,
        doc="firmware guard CRITICAL past this depth: it drains whatever the host says")
    guard_surface_depth_m: float = param(
        0.3, "m", 0.0, 100.0, doc="firmware link-loss drain ends above this depth")
    guard_persist_s: float = param(2.0, "s", 0.1, 60.0,
                                   doc="persistence filter of every guard level")
    guard_dry_run_s: float = param(
        3.0, "s", 0.5, 60.0,
        doc="an autonomous drain stops when its pump ran this long without a flow pulse")
    guard_release_depth_m: float = param(
        65.0, "m", 0.0, 12000.0, lo_open=True,
        doc="firmware releases the drop weight past this depth (persistence filtered); "
            "deeper than guard_critical_depth_m")
    guard_release_drain_s: float = param(
        20.0, "s", 1.0, 600.0,
        doc="firmware releases the drop weight when its guard drain ran this long and its "
            "reading is not shallower than at the drain's start")


@dataclass(frozen=True, kw_only=True)
class DropWeightParams:
    """The drop weight (vbs_sim.drop_weight): part of hull.dry_mass_kg and
    hull.displaced_volume_m3 while attached (trim unchanged); a release takes its mass and
    volume out of eq. 13-18. mass_kg 0: no drop weight fitted."""
    mass_kg: float = param(0.0, "kg", 0.0, 10000.0,
                           doc="mass of the weight (included in hull.dry_mass_kg)")
    volume_m3: float = param(0.0, "m^3", 0.0, 10.0,
                             doc="its volume (included in hull.displaced_volume_m3)")


@dataclass(frozen=True, kw_only=True)
class MaterialParams:
    """A Table 1 material (eq. 5)."""
    name: str = param(REQUIRED, "-")
    density_kgpm3: float = param(REQUIRED, "kg/m^3", 0.0, 30000.0, lo_open=True)
    elastic_modulus_pa: float = param(REQUIRED, "Pa", 0.0, 2.0e12, lo_open=True)
    poisson_ratio: float = param(REQUIRED, "-", 0.0, 0.5)
    compressive_yield_pa: float = param(REQUIRED, "Pa", 0.0, 1.0e11, lo_open=True)
    paper_critical_pressure_pa: float | None = param(None, "Pa", 0.0, 1.0e12)


@dataclass(frozen=True, kw_only=True)
class StabilityComponent:
    """One mass of eq. 12; z positive down from the geometric centre."""
    name: str = param(REQUIRED, "-")
    mass_kg: float = param(REQUIRED, "kg", 0.0, 10000.0)
    z_m: float = param(REQUIRED, "m", -100.0, 100.0)


@dataclass(frozen=True, kw_only=True)
class LevelSensorParams:
    """Float level sensor geometry of eq. 6-7."""
    tank_inner_radius_m: float = param(REQUIRED, "m", 0.0, 10.0, doc="R_t", lo_open=True)
    datum_radius_m: float = param(REQUIRED, "m", 0.0, 10.0, doc="R_2 of eq. 7")
    sensor_height_m: float = param(REQUIRED, "m", 0.0, 10.0, doc="h_1")
    rod_radius_m: float = param(REQUIRED, "m", 0.0, 1.0, doc="R_is")
    float_volume_m3: float = param(REQUIRED, "m^3", 0.0, 1.0, doc="V_0")


@dataclass(frozen=True, kw_only=True)
class DesignParams:
    """Inputs of the design calculators and the report (paper values, cited in the YAML)."""
    buoyancy_changes_kg: list = param([1.0, 1.5, 2.0], "kg", 0.0, 1000.0, doc="Fig. 8/9 dB values")
    paper_terminal_velocities_mps: list = param([], "m/s", 0.0, 10.0)
    paper_arrival_depth_m: float = param(60.0, "m", 0.0, 12000.0)
    paper_arrival_times_s: dict = param({}, "s")
    propeller_no_load_energy_j: float = param(40.0, "J", 0.0, 1.0e9, doc="E_0 eq. 20")
    propeller_efficiency: float = param(0.8, "-", 0.0, 1.0, doc="eta_prop eq. 20", lo_open=True)
    range_energies_kj: list = param([15.0, 20.0, 25.0], "kJ", 0.0, 1.0e6)
    range_hotel_energy_kj: float = param(70.0, "kJ", 0.0, 1.0e6)
    range_hotel_load_w: float = param(0.0, "W", 0.0, 1.0e5)
    range_fig3_hotel_loads_w: list = param([], "W", 0.0, 1.0e5)
    range_fig2b_energies_kj: list = param([], "kJ", 0.0, 1.0e6)
    paper_range_at_025_mps_m: list = param([], "m", 0.0, 1.0e7)
    paper_tank_fill_kg: float = param(5.3, "kg", 0.0, 1000.0)
    paper_tank_capacity_kg: float = param(7.24, "kg", 0.0, 1000.0)
    paper_tank_pressure_pa: float = param(3.77e5, "Pa", 0.0, 1.0e8)
    paper_cg_below_centre_m: float = param(0.05, "m", -10.0, 10.0)
    materials: list = param([], "-")
    stability_components: list = param([], "-")
    level_sensor: LevelSensorParams | None = param(None, "-")


# Which dataclass each item of a list-valued field is built as.
LIST_ITEM_TYPES = {("DesignParams", "materials"): MaterialParams,
                   ("DesignParams", "stability_components"): StabilityComponent}

# The typed top-level sections of a profile file, in file order.
SECTIONS = {"hull": HullParams, "tank": TankParams, "pump": PumpParams, "valves": ValveParams,
            "sea": SeaParams, "sensor": SensorParams, "limits": LimitsParams,
            "drop_weight": DropWeightParams, "design": DesignParams}
OPTIONAL_SECTIONS = ("drop_weight", "design")   # absent: every field's default
