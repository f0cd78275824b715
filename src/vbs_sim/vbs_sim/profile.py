"""Vehicle profiles: the YAML parameter sets of the VBS, validated into typed dataclasses.

Every parameter is declared once, here, with its unit and allowed range (field metadata);
the YAML files in ``vbs_sim/profiles/`` give the values and cite their source in comments.
``load_profile("standalone_vbs")`` (paper Table 2, the default), ``load_profile("auv_3m")``
(the 3.0 m x 0.426 m AUV of section 2) or ``load_profile("/path/to/file.yaml")``.

A ``ProfileError`` (a ``ValueError``) names the offending key, its unit and the allowed range.
The ``driver:`` and ``controller:`` sections are free-form: they are passed through as plain
dicts (``profile["driver"]``) for the driver and controller packages to validate.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
DEFAULT_PROFILE = "standalone_vbs"
# Sections passed through untyped, for other packages (they validate their own keys).
FREE_FORM_SECTIONS = ("driver", "controller")


class ProfileError(ValueError):
    """A profile value is missing, of the wrong type, or out of its allowed range."""


def param(unit: str, lo: float | None = None, hi: float | None = None, *,
          default: Any = dataclasses.MISSING, lo_open: bool = False,
          choices: tuple[str, ...] | None = None, doc: str = "") -> Any:
    """A profile field with its unit, allowed closed range [lo, hi] (lo open if lo_open)."""
    meta = {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "doc": doc}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    if isinstance(default, list | dict):
        return field(default_factory=lambda d=default: copy.deepcopy(d), metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True, kw_only=True)
class HullParams:
    """Body of the vehicle in heave (eq. 13-18)."""
    displaced_volume_m3: float = param("m^3", 0.0, 50.0, lo_open=True,
                                       doc="V_di, displaced volume fully submerged")
    dry_mass_kg: float = param("kg", 0.0, 50000.0, lo_open=True,
                               doc="mass without ballast water")
    projected_area_m2: float = param("m^2", 0.0, 100.0, lo_open=True, doc="A_p, eq. 2/13")
    drag_coefficient: float = param("-", 0.0, 5.0, lo_open=True, doc="C_D, eq. 2/13")
    added_mass_kg: float | None = param("kg", 0.0, 50000.0, default=None,
                                        doc="m_a; null: Lamb/Fossen prolate ellipsoid value")
    ellipsoid_length_m: float = param("m", 0.0, 100.0, lo_open=True,
                                      doc="equivalent prolate ellipsoid length 2a")
    ellipsoid_diameter_m: float = param("m", 0.0, 100.0, lo_open=True,
                                        doc="equivalent prolate ellipsoid diameter 2b")
    axis_orientation: str = param("-", choices=("vertical", "horizontal"),
                                  doc="ellipsoid axis vertical: heave is axial motion")
    awash_tolerance_m: float = param("m", 0.0, 1.0, default=0.01,
                                     doc="on_surface when the top is shallower than this")
    surface_damping_ratio: float = param("-", 0.0, 2.0, default=0.1,
                                         doc="heave damping ratio while piercing the surface "
                                             "(wave radiation, not in eq. 13)")


@dataclass(frozen=True, kw_only=True)
class TankParams:
    """Ballast tank and its air cushion (eq. 3-4)."""
    inner_volume_m3: float = param("m^3", 0.0, 10.0, lo_open=True, doc="V_inner")
    volumetric_efficiency: float = param("-", 0.0, 1.0, lo_open=True,
                                         doc="eta_v, usable fill fraction (eq. 3)")
    initial_water_mass_kg: float | None = param("kg", 0.0, 10000.0, default=None,
                                                doc="null: the neutral water mass")
    air_reference_pressure_pa: float = param("Pa", 0.0, 1.0e8, lo_open=True,
                                             doc="P_a: air pressure when the tank was sealed")
    air_reference_water_volume_m3: float = param("m^3", 0.0, 10.0, default=0.0,
                                                 doc="water volume when the tank was sealed")
    polytropic_index: float = param("-", 1.0, 1.4, default=1.0,
                                    doc="n in p V^n = const; 1 = isothermal Boyle (eq. 4)")
    relief_cracking_pressure_pa: float = param("Pa", 0.0, 1.0e8, lo_open=True,
                                               doc="relief opens at p_tank - p_sea above this")
    min_air_volume_fraction: float = param("-", 0.0, 0.1, lo_open=True, default=1.0e-4,
                                           doc="numerical floor of the air volume")
    shell_mean_radius_m: float = param("m", 0.0, 10.0, lo_open=True, doc="R_m (eq. 5)")
    shell_thickness_m: float = param("m", 0.0, 1.0, lo_open=True, doc="t (eq. 5)")
    shell_material: str = param("-", doc="name of a design.materials entry")


@dataclass(frozen=True, kw_only=True)
class PumpParams:
    """Diaphragm positive-displacement pump (one per path, identical)."""
    rated_flow_lpm: float = param("L/min", 0.0, 1000.0, lo_open=True,
                                  doc="free flow at the nominal voltage")
    nominal_voltage_v: float = param("V", 0.0, 100.0, lo_open=True)
    min_voltage_v: float = param("V", 0.0, 100.0, lo_open=True, doc="below: pump stalls")
    max_voltage_v: float = param("V", 0.0, 100.0, lo_open=True, doc="above: clipped")
    shutoff_pressure_pa: float = param("Pa", 0.0, 1.0e8, lo_open=True,
                                       doc="pressure switch: no flow at or above this dp")
    flow_fraction_at_shutoff: float = param("-", 0.0, 1.0, default=0.0,
                                            doc="Q / Q_free just below the shut-off "
                                                "(0: linear curve to zero)")
    no_load_current_a: float = param("A", 0.0, 100.0, doc="current at zero hydraulic load")
    hydraulic_efficiency: float = param("-", 0.0, 1.0, lo_open=True,
                                        doc="hydraulic power / (electrical - no-load)")


@dataclass(frozen=True, kw_only=True)
class ValveParams:
    """Normally-closed solenoid valves on the fill and drain paths."""
    orifice_diameter_m: float = param("m", 0.0, 0.1, lo_open=True,
                                      doc="effective orifice of a valve path (passive flow)")
    discharge_coefficient: float = param("-", 0.0, 1.0, lo_open=True)
    laminar_transition_pa: float = param("Pa", 0.0, 1.0e5, lo_open=True,
                                         doc="below this the orifice flow is linear in dp")
    coil_power_w: float = param("W", 0.0, 100.0, doc="electrical power of one open valve")


@dataclass(frozen=True, kw_only=True)
class SeaParams:
    """Sea water and the environment."""
    density_model: str = param("-", choices=("constant", "gsw"), default="constant")
    density_kgpm3: float = param("kg/m^3", 900.0, 1100.0, doc="rho_f (constant model)")
    gravity_mps2: float = param("m/s^2", 9.7, 9.9, doc="g")
    atmospheric_pressure_pa: float = param("Pa", 5.0e4, 1.5e5)
    floor_depth_m: float | None = param("m", 0.0, 12000.0, lo_open=True, default=None,
                                        doc="sea floor depth; null: no floor")
    practical_salinity_psu: float = param("PSU", 0.0, 42.0, default=35.0, doc="gsw model")
    temperature_c: float = param("degC", -2.0, 40.0, default=15.0, doc="gsw model (in situ)")
    latitude_deg: float = param("deg", -90.0, 90.0, default=0.0, doc="gsw model")
    longitude_deg: float = param("deg", -180.0, 360.0, default=0.0, doc="gsw model")
    table_max_depth_m: float = param("m", 1.0, 12000.0, default=200.0,
                                     doc="gsw model: depth table extent")
    table_step_m: float = param("m", 0.01, 100.0, default=0.5, doc="gsw model: table step")


@dataclass(frozen=True, kw_only=True)
class TransducerParams:
    """Pressure transducer (eq. 10): V = V_offset + P_gauge[MPa] / slope."""
    slope_mpa_per_v: float = param("MPa/V", 0.0, 100.0, lo_open=True)
    offset_v: float = param("V", 0.0, 5.0, doc="V_offset at zero gauge pressure")
    noise_std_v: float = param("V", 0.0, 1.0, default=0.0, doc="white noise on the output")
    supply_v: float = param("V", 0.0, 30.0, lo_open=True, doc="output clipped to [0, supply]")


@dataclass(frozen=True, kw_only=True)
class AdcParams:
    """Uno ADC (eq. 8-9)."""
    bits: int = param("bit", 1, 24)
    vref_v: float = param("V", 0.0, 30.0, lo_open=True)
    eq9_counts_max: int = param("count", 1, 2 ** 24, doc="denominator of eq. 9 (paper: 1023)")
    oversample: int = param("-", 1, 4096, default=1, doc="samples averaged per reading")


@dataclass(frozen=True, kw_only=True)
class FlowSensorParams:
    """Hall-effect turbine flow sensor."""
    pulses_per_litre: float = param("1/L", 0.0, 1.0e6, lo_open=True)
    min_flow_lpm: float = param("L/min", 0.0, 100.0, default=0.0,
                                doc="below this the rotor does not turn")


@dataclass(frozen=True, kw_only=True)
class SensorParams:
    transducer: TransducerParams
    adc: AdcParams
    flow: FlowSensorParams


@dataclass(frozen=True, kw_only=True)
class LimitsParams:
    """Operating limits (used by the driver's interlocks and the report)."""
    rated_depth_m: float = param("m", 0.0, 12000.0, lo_open=True)
    pump_max_pressure_pa: float = param("Pa", 0.0, 1.0e8, lo_open=True)
    max_fill_fraction: float = param("-", 0.0, 1.0, lo_open=True)
    min_fill_fraction: float = param("-", 0.0, 1.0, default=0.0)
    sensor_max_depth_m: float = param("m", 0.0, 12000.0, lo_open=True)
    # the Uno firmware's own depth guard (vbs_sim.uno_guard -> vbs_uno.guard.GuardConfig)
    guard_fill_floor_depth_m: float = param(
        "m", 0.0, 12000.0, default=60.5, lo_open=True,
        doc="firmware refuses fill commands at or below this depth")
    guard_warning_depth_m: float = param("m", 0.0, 12000.0, default=61.0, lo_open=True,
                                         doc="firmware guard WARNING past this depth")
    guard_critical_depth_m: float = param(
        "m", 0.0, 12000.0, default=62.0, lo_open=True,
        doc="firmware guard CRITICAL past this depth: it drains whatever the host says")
    guard_surface_depth_m: float = param(
        "m", 0.0, 100.0, default=0.3, doc="firmware link-loss drain ends above this depth")
    guard_persist_s: float = param("s", 0.1, 60.0, default=2.0,
                                   doc="persistence filter of every guard level")
    guard_dry_run_s: float = param(
        "s", 0.5, 60.0, default=3.0,
        doc="an autonomous drain stops when its pump ran this long without a flow pulse")


@dataclass(frozen=True, kw_only=True)
class MaterialParams:
    """A Table 1 material (eq. 5)."""
    name: str = param("-")
    density_kgpm3: float = param("kg/m^3", 0.0, 30000.0, lo_open=True)
    elastic_modulus_pa: float = param("Pa", 0.0, 2.0e12, lo_open=True)
    poisson_ratio: float = param("-", 0.0, 0.5)
    compressive_yield_pa: float = param("Pa", 0.0, 1.0e11, lo_open=True)
    paper_critical_pressure_pa: float | None = param("Pa", 0.0, 1.0e12, default=None)


@dataclass(frozen=True, kw_only=True)
class StabilityComponent:
    """One mass of eq. 12; z positive down from the geometric centre."""
    name: str = param("-")
    mass_kg: float = param("kg", 0.0, 10000.0)
    z_m: float = param("m", -100.0, 100.0)


@dataclass(frozen=True, kw_only=True)
class LevelSensorParams:
    """Float level sensor geometry of eq. 6-7."""
    tank_inner_radius_m: float = param("m", 0.0, 10.0, lo_open=True, doc="R_t")
    datum_radius_m: float = param("m", 0.0, 10.0, doc="R_2 of eq. 7")
    sensor_height_m: float = param("m", 0.0, 10.0, doc="h_1")
    rod_radius_m: float = param("m", 0.0, 1.0, doc="R_is")
    float_volume_m3: float = param("m^3", 0.0, 1.0, doc="V_0")


@dataclass(frozen=True, kw_only=True)
class DesignParams:
    """Inputs of the design calculators and the report (paper values, cited in the YAML)."""
    buoyancy_changes_kg: list = param("kg", 0.0, 1000.0, default=[1.0, 1.5, 2.0],
                                      doc="Fig. 8/9 dB values")
    paper_terminal_velocities_mps: list = param("m/s", 0.0, 10.0, default=[])
    paper_arrival_depth_m: float = param("m", 0.0, 12000.0, default=60.0)
    paper_arrival_times_s: dict = param("s", default={})
    propeller_no_load_energy_j: float = param("J", 0.0, 1.0e9, default=40.0, doc="E_0 eq. 20")
    propeller_efficiency: float = param("-", 0.0, 1.0, lo_open=True, default=0.8,
                                        doc="eta_prop eq. 20")
    range_energies_kj: list = param("kJ", 0.0, 1.0e6, default=[15.0, 20.0, 25.0])
    range_hotel_energy_kj: float = param("kJ", 0.0, 1.0e6, default=70.0)
    range_hotel_load_w: float = param("W", 0.0, 1.0e5, default=0.0)
    range_fig3_hotel_loads_w: list = param("W", 0.0, 1.0e5, default=[])
    range_fig2b_energies_kj: list = param("kJ", 0.0, 1.0e6, default=[])
    paper_range_at_025_mps_m: list = param("m", 0.0, 1.0e7, default=[])
    paper_tank_fill_kg: float = param("kg", 0.0, 1000.0, default=5.3)
    paper_tank_capacity_kg: float = param("kg", 0.0, 1000.0, default=7.24)
    paper_tank_pressure_pa: float = param("Pa", 0.0, 1.0e8, default=3.77e5)
    paper_cg_below_centre_m: float = param("m", -10.0, 10.0, default=0.05)
    materials: list = param("-", default=[])
    stability_components: list = param("-", default=[])
    level_sensor: LevelSensorParams | None = param("-", default=None)


_LIST_ITEM_TYPES = {("DesignParams", "materials"): MaterialParams,
                    ("DesignParams", "stability_components"): StabilityComponent}


@dataclass(frozen=True, eq=False)
class VehicleProfile:
    """A validated profile. Typed sections as attributes; ``profile[key]`` gives the raw
    YAML section as a plain dict (free-form ``driver``/``controller`` are only there)."""
    name: str
    description: str
    hull: HullParams
    tank: TankParams
    pump: PumpParams
    valves: ValveParams
    sea: SeaParams
    sensor: SensorParams
    limits: LimitsParams
    design: DesignParams
    source_path: str
    raw: dict

    def __getitem__(self, key: str) -> Any:
        if key in FREE_FORM_SECTIONS:
            return self.raw.get(key) or {}
        if key not in self.raw:
            raise KeyError(f"profile {self.name!r} has no section {key!r}; "
                           f"sections: {sorted(self.raw)}")
        return self.raw[key]

    def get(self, key: str, default: Any = None) -> Any:
        if key in FREE_FORM_SECTIONS:
            return self.raw.get(key) or (default if default is not None else {})
        return self.raw.get(key, default)

    # ---- derived quantities (constant-density surface values)
    @property
    def surface_density_kgpm3(self) -> float:
        from vbs_sim.seawater import SeaWater  # local: seawater imports this module
        return SeaWater(self.sea).density_kgpm3(0.0)

    @property
    def neutral_mass_kg(self) -> float:
        """rho_f * V_di: the total mass at which dB = 0 (eq. 14), Table 2's m."""
        return self.surface_density_kgpm3 * self.hull.displaced_volume_m3

    @property
    def neutral_water_mass_kg(self) -> float:
        return self.neutral_mass_kg - self.hull.dry_mass_kg

    @property
    def max_water_mass_kg(self) -> float:
        """Usable water mass: eta_v * V_inner * rho (eq. 3 solved for dB)."""
        return (self.limits.max_fill_fraction * self.tank.inner_volume_m3
                * self.surface_density_kgpm3)

    @property
    def added_mass_kg(self) -> float:
        """m_a: the profile value, or the prolate-ellipsoid value when it is null."""
        if self.hull.added_mass_kg is not None:
            return self.hull.added_mass_kg
        from vbs_sim.added_mass import heave_added_mass_kg
        return heave_added_mass_kg(self.hull, self.surface_density_kgpm3)

    @property
    def vertical_extent_m(self) -> float:
        """Height of the hull (ellipsoid) in the water column, for emergence at the surface."""
        h = self.hull
        return h.ellipsoid_length_m if h.axis_orientation == "vertical" else h.ellipsoid_diameter_m

    def material(self, name: str) -> MaterialParams:
        for m in self.design.materials:
            if m.name == name:
                return m
        raise ProfileError(f"{self.name}: no design.materials entry named {name!r}; "
                           f"names: {[m.name for m in self.design.materials]}")


# --------------------------------------------------------------------------- loading
def _fmt_range(meta: dict) -> str:
    if meta.get("choices"):
        return "one of " + ", ".join(meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return "any"
    left = "(" if meta.get("lo_open") else "["
    return f"{left}{lo}, {hi}]"


def _check_number(where: str, value: Any, meta: dict, integer: bool) -> float | int:
    unit = meta.get("unit", "-")
    if isinstance(value, str):  # PyYAML (YAML 1.1) reads "3.0e5" as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ProfileError(f"{where} = {value!r}: expected a number [{unit}], "
                           f"allowed {_fmt_range(meta)}")
    if integer and not float(value).is_integer():
        raise ProfileError(f"{where} = {value!r}: expected an integer [{unit}]")
    if not math.isfinite(float(value)):
        raise ProfileError(f"{where} = {value!r} [{unit}] is not finite")
    lo, hi = meta.get("lo"), meta.get("hi")
    too_low = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
    too_high = hi is not None and value > hi
    if too_low or too_high:
        raise ProfileError(f"{where} = {value!r} [{unit}] is out of range; "
                           f"allowed {_fmt_range(meta)}")
    return int(value) if integer else float(value)


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], True
    return tp, False


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ProfileError(f"{where}: expected a mapping of keys, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ProfileError(f"{where}: unknown key(s) {unknown}; allowed keys: {sorted(names)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        key = f"{where}.{f.name}"
        meta = dict(f.metadata)
        if f.name not in data:
            has_default = (f.default is not dataclasses.MISSING
                           or f.default_factory is not dataclasses.MISSING)
            if not has_default:
                raise ProfileError(f"{key} is missing [{meta.get('unit', '-')}], "
                                   f"allowed {_fmt_range(meta)}")
            continue
        tp, optional = _strip_optional(hints[f.name])
        value = data[f.name]
        if value is None:
            if not optional:
                raise ProfileError(f"{key} must not be null [{meta.get('unit', '-')}]")
            kwargs[f.name] = None
            continue
        kwargs[f.name] = _convert(cls, f.name, tp, value, meta, key)
    return cls(**kwargs)


def _convert(cls: type, name: str, tp: Any, value: Any, meta: dict, key: str) -> Any:
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key)
    if tp is float or tp is int:
        return _check_number(key, value, meta, integer=tp is int)
    if tp is str:
        if not isinstance(value, str):
            raise ProfileError(f"{key} = {value!r}: expected a string")
        if meta.get("choices") and value not in meta["choices"]:
            raise ProfileError(f"{key} = {value!r}: allowed {_fmt_range(meta)}")
        return value
    if tp is list:
        if not isinstance(value, list):
            raise ProfileError(f"{key} = {value!r}: expected a list [{meta.get('unit', '-')}]")
        item_cls = _LIST_ITEM_TYPES.get((cls.__name__, name))
        if item_cls is not None:
            return [_build(item_cls, v, f"{key}[{i}]") for i, v in enumerate(value)]
        return [_check_number(f"{key}[{i}]", v, meta, integer=False) for i, v in enumerate(value)]
    if tp is dict:
        if not isinstance(value, dict):
            raise ProfileError(f"{key} = {value!r}: expected a mapping")
        return {str(k): _check_number(f"{key}.{k}", v, meta, integer=False)
                for k, v in value.items()}
    raise ProfileError(f"{key}: unsupported parameter type {tp}")  # pragma: no cover


def _cross_checks(p: VehicleProfile) -> None:
    """Relations between keys that single ranges cannot express."""
    pu = p.pump
    if not pu.min_voltage_v <= pu.nominal_voltage_v <= pu.max_voltage_v:
        raise ProfileError(f"{p.name}: pump voltages must satisfy min_voltage_v <= "
                           f"nominal_voltage_v <= max_voltage_v [V], got {pu.min_voltage_v}, "
                           f"{pu.nominal_voltage_v}, {pu.max_voltage_v}")
    if p.limits.min_fill_fraction >= p.limits.max_fill_fraction:
        raise ProfileError(f"{p.name}: limits.min_fill_fraction ({p.limits.min_fill_fraction}) "
                           f"must be below limits.max_fill_fraction ({p.limits.max_fill_fraction})")
    if p.tank.air_reference_water_volume_m3 >= p.tank.inner_volume_m3:
        raise ProfileError(f"{p.name}: tank.air_reference_water_volume_m3 must be below "
                           f"tank.inner_volume_m3 [m^3]")
    w_neutral = p.neutral_water_mass_kg
    w_max = p.tank.inner_volume_m3 * p.surface_density_kgpm3
    if not 0.0 <= w_neutral <= w_max:
        raise ProfileError(
            f"{p.name}: hull.dry_mass_kg = {p.hull.dry_mass_kg} kg makes the neutral water mass "
            f"{w_neutral:.3f} kg (rho*V_di - dry mass), outside the tank's [0, {w_max:.3f}] kg")
    w0 = p.tank.initial_water_mass_kg
    if w0 is not None and w0 > w_max:
        raise ProfileError(f"{p.name}: tank.initial_water_mass_kg = {w0} kg exceeds the tank "
                           f"capacity {w_max:.3f} kg [0, {w_max:.3f}]")
    if p.sensor.transducer.offset_v >= p.sensor.transducer.supply_v:
        raise ProfileError(f"{p.name}: sensor.transducer.offset_v must be below supply_v [V]")
    if p.design.materials and p.tank.shell_material not in {m.name for m in p.design.materials}:
        p.material(p.tank.shell_material)  # raises with the list of names
    for section in FREE_FORM_SECTIONS:
        if p.raw.get(section) is not None and not isinstance(p.raw[section], dict):
            raise ProfileError(f"{p.name}: section {section!r} must be a mapping")


def _apply_overrides(raw: dict, overrides: dict[str, Any]) -> None:
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = raw
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        node[parts[-1]] = value


def _deep_merge(base: dict, top: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and value:
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _resolve_extends(raw: dict, path: Path, seen: tuple[Path, ...]) -> dict:
    """A profile may name a base profile in ``extends``; its keys override the base's."""
    base_name = raw.get("extends")
    if base_name is None:
        return copy.deepcopy(raw)
    base_path = resolve_profile_path(base_name)
    if base_path.resolve() in seen:
        raise ProfileError(f"{path}: extends {base_name!r} makes a cycle")
    base_raw = yaml.safe_load(base_path.read_text()) or {}
    base = _resolve_extends(base_raw, base_path, seen + (base_path.resolve(),))
    merged = _deep_merge(base, raw)
    merged.pop("extends", None)
    return merged


def resolve_profile_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.exists():
            raise ProfileError(f"profile file {str(p)!r} does not exist")
        return p
    candidate = PROFILE_DIR / f"{name_or_path}.yaml"
    if not candidate.exists():
        names = sorted(q.stem for q in PROFILE_DIR.glob("*.yaml"))
        raise ProfileError(f"no profile named {str(name_or_path)!r}; known profiles: {names}")
    return candidate


def load_profile(name_or_path: str | Path = DEFAULT_PROFILE,
                 overrides: dict[str, Any] | None = None) -> VehicleProfile:
    """Load and validate a profile by name (``vbs_sim/profiles/<name>.yaml``) or by path.

    ``overrides`` maps dotted keys to values, e.g. ``{"hull.drag_coefficient": 0.9}``,
    applied before validation (so they are validated too).
    """
    path = resolve_profile_path(name_or_path)
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ProfileError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(raw, dict):
        raise ProfileError(f"{path}: the top level must be a mapping of sections")
    raw = _resolve_extends(raw, path, seen=(path.resolve(),))
    if overrides:
        _apply_overrides(raw, overrides)
    name = str(raw.get("name", path.stem))
    typed = {"hull": HullParams, "tank": TankParams, "pump": PumpParams,
             "valves": ValveParams, "sea": SeaParams, "sensor": SensorParams,
             "limits": LimitsParams, "design": DesignParams}
    allowed = set(typed) | set(FREE_FORM_SECTIONS) | {"name", "description", "extends"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ProfileError(f"{name}: unknown section(s) {unknown}; allowed: {sorted(allowed)}")
    sections = {}
    for key, cls in typed.items():
        data = raw.get(key, {} if key == "design" else None)
        if data is None:
            raise ProfileError(f"{name}: section {key!r} is missing")
        sections[key] = _build(cls, data, f"{name}: {key}")
    profile = VehicleProfile(name=name, description=str(raw.get("description", "")),
                             source_path=str(path), raw=raw, **sections)
    _cross_checks(profile)
    return profile


def parameter_table() -> list[dict[str, Any]]:
    """Every declared parameter with its unit and range (for docs and the report)."""
    rows = []

    def walk(cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            tp, _ = _strip_optional(hints[f.name])
            if dataclasses.is_dataclass(tp):
                walk(tp, f"{prefix}{f.name}.")
                continue
            rows.append({"key": prefix + f.name, "unit": f.metadata.get("unit", "-"),
                         "allowed": _fmt_range(dict(f.metadata)),
                         "doc": f.metadata.get("doc", "")})

    for key, cls in (("hull", HullParams), ("tank", TankParams), ("pump", PumpParams),
                     ("valves", ValveParams), ("sea", SeaParams), ("sensor", SensorParams),
                     ("limits", LimitsParams)):
        walk(cls, key + ".")
    return rows
