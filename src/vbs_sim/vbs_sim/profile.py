"""Vehicle profiles: load a YAML parameter set of the VBS into a validated ``VehicleProfile``.

The fields, with unit and allowed range, are declared in ``profile_schema``; values are
checked by ``profile_validation``. The YAML files in ``vbs_sim/profiles/`` give the values and
cite their source in comments. ``load_profile("standalone_vbs")`` (paper Table 2, the
default), ``load_profile("auv_3m")`` (the 3.0 m x 0.426 m AUV of section 2) or
``load_profile("/path/to/file.yaml")``. A profile may name a base profile in ``extends``
(deep merge); dotted ``overrides`` apply before validation; ``_cross_checks`` then checks
the relations between keys that single ranges cannot express.

A ``ProfileError`` (``profile_schema``, a ``ValueError``) names the offending key, its unit
and the allowed range. The ``driver:`` and ``controller:`` sections are free-form: they are
passed through as plain dicts (``profile["driver"]``) for the driver and controller packages
to validate.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from vbs_sim.added_mass import heave_added_mass_kg
from vbs_sim.mappings import deep_merge
from vbs_sim.parameters import specs_of
from vbs_sim.profile_schema import (
    OPTIONAL_SECTIONS,
    SECTIONS,
    DesignParams,
    DropWeightParams,
    HullParams,
    LimitsParams,
    MaterialParams,
    ProfileError,
    PumpParams,
    SeaParams,
    SensorParams,
    TankParams,
    ValveParams,
)
from vbs_sim.profile_validation import build_section
from vbs_sim.seawater import SeaWater

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
DEFAULT_PROFILE = "standalone_vbs"
# Sections passed through untyped, for other packages (they validate their own keys).
FREE_FORM_SECTIONS = ("driver", "controller")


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
    drop_weight: DropWeightParams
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
        return SeaWater(self.sea).density_kgpm3(0.0)

    @property
    def neutral_mass_kg(self) -> float:
        """rho_f * V_di: the total mass at which dB = 0 (eq. 14), Table 2's m."""
        return self.surface_density_kgpm3 * self.hull.displaced_volume_m3

    @property
    def neutral_water_mass_kg(self) -> float:
        return self.neutral_mass_kg - self.hull.dry_mass_kg

    @property
    def initial_water_mass_kg(self) -> float:
        """Water mass at start: the tank's ``initial_water_mass_kg``, else the neutral mass."""
        w0 = self.tank.initial_water_mass_kg
        return self.neutral_water_mass_kg if w0 is None else float(w0)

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
    dw, hull = p.drop_weight, p.hull
    if dw.mass_kg > 0.0 and not (dw.mass_kg < hull.dry_mass_kg
                                 and dw.volume_m3 < hull.displaced_volume_m3
                                 and dw.mass_kg > p.surface_density_kgpm3 * dw.volume_m3):
        raise ProfileError(
            f"{p.name}: drop_weight.mass_kg = {dw.mass_kg} kg, volume_m3 = {dw.volume_m3} m^3: "
            f"must be part of hull.dry_mass_kg ({hull.dry_mass_kg} kg) and "
            f"hull.displaced_volume_m3 ({hull.displaced_volume_m3} m^3) and denser than the "
            f"sea ({p.surface_density_kgpm3:g} kg/m^3)")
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
    merged = deep_merge(base, raw)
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
    allowed = set(SECTIONS) | set(FREE_FORM_SECTIONS) | {"name", "description", "extends"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ProfileError(f"{name}: unknown section(s) {unknown}; allowed: {sorted(allowed)}")
    sections = {}
    for key, cls in SECTIONS.items():
        data = raw.get(key, {} if key in OPTIONAL_SECTIONS else None)
        if data is None:
            raise ProfileError(f"{name}: section {key!r} is missing")
        sections[key] = build_section(cls, data, f"{name}: {key}")
    profile = VehicleProfile(name=name, description=str(raw.get("description", "")),
                             source_path=str(path), raw=raw, **sections)
    _cross_checks(profile)
    return profile


def parameter_table() -> list[dict[str, Any]]:
    """Every declared parameter with its unit and range (for docs and the report)."""
    return [{"key": spec.name, "unit": spec.unit, "allowed": spec.allowed(), "doc": spec.doc}
            for key, cls in SECTIONS.items()
            if key != "design"            # inputs of the report, not parameters of the vehicle
            for spec in specs_of(cls, key + ".")]
