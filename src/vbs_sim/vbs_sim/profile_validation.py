"""Validation of profile values: YAML data -> the schema's dataclasses, every value checked.

``build_section(cls, data, where)`` builds a ``profile_schema`` dataclass from a YAML mapping,
checking each key against its field's ``vbs_sim.parameters.ParamSpec``: unknown and missing
keys, types, finite numbers, the allowed range or choices. A ``ProfileError`` names the key
(``where``), its unit and range.
"""
from __future__ import annotations

import dataclasses
import typing
from typing import Any

from vbs_sim.parameters import (
    ParameterError,
    ParamSpec,
    check_choice,
    check_number,
    field_spec,
    strip_optional,
)
from vbs_sim.profile_schema import LIST_ITEM_TYPES, ProfileError


def build_section(cls: type, data: Any, where: str) -> Any:
    """The dataclass ``cls`` from the YAML mapping ``data``; ``where`` prefixes error keys."""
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
        spec = field_spec(f, hints[f.name], key) or ParamSpec(key)
        if f.name not in data:
            has_default = (f.default is not dataclasses.MISSING
                           or f.default_factory is not dataclasses.MISSING)
            if not has_default:
                raise ProfileError(f"{key} is missing [{spec.unit}], allowed {spec.allowed()}")
            continue
        tp, optional = strip_optional(hints[f.name])
        value = data[f.name]
        if value is None:
            if not optional:
                raise ProfileError(f"{key} must not be null [{spec.unit}]")
            kwargs[f.name] = None
            continue
        try:
            kwargs[f.name] = convert_value(cls, f.name, tp, value, spec)
        except ParameterError as exc:
            if isinstance(exc, ProfileError):
                raise
            raise ProfileError(str(exc)) from None
    return cls(**kwargs)


def convert_value(cls: type, name: str, tp: Any, value: Any, spec: ParamSpec) -> Any:
    """One value of field ``name`` of ``cls`` (type ``tp``), checked and converted."""
    key = spec.name
    if dataclasses.is_dataclass(tp):
        return build_section(tp, value, key)
    if tp is float or tp is int:
        return check_number(spec, value, key, integer=tp is int)
    if tp is str:
        return check_choice(spec, value, key)
    if tp is list:
        if not isinstance(value, list):
            raise ProfileError(f"{key} = {value!r}: expected a list [{spec.unit}]")
        item_cls = LIST_ITEM_TYPES.get((cls.__name__, name))
        if item_cls is not None:
            return [build_section(item_cls, v, f"{key}[{i}]") for i, v in enumerate(value)]
        return [check_number(spec, v, f"{key}[{i}]", integer=False) for i, v in enumerate(value)]
    if tp is dict:
        if not isinstance(value, dict):
            raise ProfileError(f"{key} = {value!r}: expected a mapping")
        return {str(k): check_number(spec, v, f"{key}.{k}", integer=False)
                for k, v in value.items()}
    raise ProfileError(f"{key}: unsupported parameter type {tp}")  # pragma: no cover
