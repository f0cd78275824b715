"""Validation of profile values: YAML data -> the schema's dataclasses, every value checked.

``build_section(cls, data, where)`` builds a ``profile_schema`` dataclass from a YAML mapping,
checking each key against its field: unknown and missing keys, types, finite numbers, the
allowed range or choices. A ``ProfileError`` names the key (``where``), its unit and range.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any

from vbs_sim.profile_schema import LIST_ITEM_TYPES, ProfileError


def format_range(meta: dict) -> str:
    """A field's allowed values as text: "one of a, b", "[lo, hi]", "(lo, hi]" or "any"."""
    if meta.get("choices"):
        return "one of " + ", ".join(meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return "any"
    left = "(" if meta.get("lo_open") else "["
    return f"{left}{lo}, {hi}]"


def check_number(where: str, value: Any, meta: dict, integer: bool) -> float | int:
    """``value`` as a finite float (or int) within the field's range, else ProfileError."""
    unit = meta.get("unit", "-")
    if isinstance(value, str):  # PyYAML (YAML 1.1) reads "3.0e5" as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ProfileError(f"{where} = {value!r}: expected a number [{unit}], "
                           f"allowed {format_range(meta)}")
    if integer and not float(value).is_integer():
        raise ProfileError(f"{where} = {value!r}: expected an integer [{unit}]")
    if not math.isfinite(float(value)):
        raise ProfileError(f"{where} = {value!r} [{unit}] is not finite")
    lo, hi = meta.get("lo"), meta.get("hi")
    too_low = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
    too_high = hi is not None and value > hi
    if too_low or too_high:
        raise ProfileError(f"{where} = {value!r} [{unit}] is out of range; "
                           f"allowed {format_range(meta)}")
    return int(value) if integer else float(value)


def strip_optional(tp: Any) -> tuple[Any, bool]:
    """(T, True) for an ``T | None`` annotation, (tp, False) otherwise."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], True
    return tp, False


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
        meta = dict(f.metadata)
        if f.name not in data:
            has_default = (f.default is not dataclasses.MISSING
                           or f.default_factory is not dataclasses.MISSING)
            if not has_default:
                raise ProfileError(f"{key} is missing [{meta.get('unit', '-')}], "
                                   f"allowed {format_range(meta)}")
            continue
        tp, optional = strip_optional(hints[f.name])
        value = data[f.name]
        if value is None:
            if not optional:
                raise ProfileError(f"{key} must not be null [{meta.get('unit', '-')}]")
            kwargs[f.name] = None
            continue
        kwargs[f.name] = convert_value(cls, f.name, tp, value, meta, key)
    return cls(**kwargs)


def convert_value(cls: type, name: str, tp: Any, value: Any, meta: dict, key: str) -> Any:
    """One value of field ``name`` of ``cls`` (type ``tp``), checked and converted."""
    if dataclasses.is_dataclass(tp):
        return build_section(tp, value, key)
    if tp is float or tp is int:
        return check_number(key, value, meta, integer=tp is int)
    if tp is str:
        if not isinstance(value, str):
            raise ProfileError(f"{key} = {value!r}: expected a string")
        if meta.get("choices") and value not in meta["choices"]:
            raise ProfileError(f"{key} = {value!r}: allowed {format_range(meta)}")
        return value
    if tp is list:
        if not isinstance(value, list):
            raise ProfileError(f"{key} = {value!r}: expected a list [{meta.get('unit', '-')}]")
        item_cls = LIST_ITEM_TYPES.get((cls.__name__, name))
        if item_cls is not None:
            return [build_section(item_cls, v, f"{key}[{i}]") for i, v in enumerate(value)]
        return [check_number(f"{key}[{i}]", v, meta, integer=False) for i, v in enumerate(value)]
    if tp is dict:
        if not isinstance(value, dict):
            raise ProfileError(f"{key} = {value!r}: expected a mapping")
        return {str(k): check_number(f"{key}.{k}", v, meta, integer=False)
                for k, v in value.items()}
    raise ProfileError(f"{key}: unsupported parameter type {tp}")  # pragma: no cover
