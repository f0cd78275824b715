"""The one way to state a parameter: name, default, unit, allowed range or choices, and doc.

Plain Python (no rclpy), so the nodes, the launcher (which checks a graph's parameters
before it starts anything), the libraries' configuration dataclasses and the vehicle
profile's schema all share it:

- ``ParamSpec``: one parameter. ``spec.check(value)`` returns the value converted to the
  parameter's kind (an int for a float parameter becomes a float, list items likewise) or
  raises ``ParameterError``, whose message is one line naming the parameter, the value, the
  unit and what is allowed.
- ``validate(specs, values, checks=())``: a complete, converted set of values (defaults for
  what is not given); unknown names are refused with the known ones.
- ``param(default, unit, lo, hi, doc, choices)``: a dataclass field carrying its ParamSpec,
  so a range is written once, next to the field it limits; ``specs_of(cls, prefix)`` lists
  the ParamSpecs of a dataclass (nested dataclasses flattened to dotted names),
  ``from_flat(cls, values, prefix)`` builds one from such dotted values, and
  ``check_fields(instance)`` checks an instance (its ``__post_init__`` calls it).
- ``markdown_table(specs)``: the parameter tables of the READMEs are generated from here.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any


class _Required:
    """The default of a parameter that must be given (``REQUIRED``)."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
KINDS = ("bool", "integer", "double", "string", "double_array", "string_array")
META_KEY = "param"                    # where param() keeps the ParamSpec in a field


class ParameterError(ValueError):
    """A parameter value of the wrong type or outside its range; the message (one line)
    names the parameter, the value, the unit and what is allowed."""


def _kind_of_value(value: Any) -> str | None:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list | tuple) and value:
        item = _kind_of_value(value[0])
        if item in ("integer", "double"):
            return "double_array"
        if item == "string":
            return "string_array"
    return None


def _kind_of_type(tp: Any) -> str | None:
    tp, _ = strip_optional(tp)
    return {bool: "bool", int: "integer", float: "double", str: "string"}.get(tp)


def strip_optional(tp: Any) -> tuple[Any, bool]:
    """(T, True) for an ``T | None`` annotation, (tp, False) otherwise."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], True
    return tp, False


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. ``lo``/``hi`` bound a number (or every item of a number list),
    inclusive unless ``lo_open``; ``choices`` list the strings allowed. ``kind`` (one of
    KINDS) follows from the default unless given."""

    name: str
    default: Any = REQUIRED
    unit: str = "-"
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    doc: str = ""
    lo_open: bool = False
    kind: str | None = None

    def __post_init__(self) -> None:
        if self.kind is None:
            kind = _kind_of_value(self.default)
            if kind is None and self.default is REQUIRED:   # no default to tell: the limits
                kind = "string" if self.choices else (
                    "double" if self.lo is not None or self.hi is not None else None)
            object.__setattr__(self, "kind", kind)
        if self.kind is not None and self.kind not in KINDS:
            raise TypeError(f"parameter {self.name}: kind {self.kind!r} is not one of {KINDS}")
        object.__setattr__(self, "choices", tuple(self.choices))

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def allowed(self) -> str:
        """What is allowed, as text: "one of a, b", "[lo, hi]", "(lo, hi]", ">= lo" or "any"."""
        return format_range(self.choices, self.lo, self.hi, self.lo_open)

    def describe(self) -> str:
        """One line for a ParameterDescriptor: the doc, the unit and what is allowed."""
        doc = f"{self.doc}; " if self.doc else ""
        return f"{doc}unit {self.unit}; allowed {self.allowed()}"

    def check(self, value: Any) -> Any:
        """``value`` converted to this parameter's kind, or ParameterError (one line)."""
        where, kind = self.name, self.kind
        if kind in ("double", "integer"):
            return check_number(self, value, where, integer=kind == "integer")
        if kind == "bool":
            if not isinstance(value, bool):
                raise ParameterError(f"{where} = {value!r}: expected true or false")
            return value
        if kind == "string":
            return check_choice(self, value, where)
        if kind in ("double_array", "string_array"):
            what = "numbers" if kind == "double_array" else "strings"
            if not isinstance(value, list | tuple) or not value:
                raise ParameterError(f"{where} = {value!r}: expected a non-empty list of "
                                     f"{what} [{self.unit}], allowed {self.allowed()}")
            if kind == "string_array":
                return [check_choice(self, v, f"{where}[{i}]") for i, v in enumerate(value)]
            return [check_number(self, v, f"{where}[{i}]", integer=False)
                    for i, v in enumerate(value)]
        return value   # no kind (a profile field of a compound type): checked by its caller


def format_range(choices: tuple[str, ...] = (), lo: float | None = None,
                 hi: float | None = None, lo_open: bool = False) -> str:
    """Allowed values as text: "one of a, b", "[lo, hi]", "(lo, hi]", ">= lo", "<= hi", "any"."""
    if choices:
        return "one of " + ", ".join(c or "''" for c in choices)
    if lo is None and hi is None:
        return "any"
    if hi is None:
        return f"> {lo}" if lo_open else f">= {lo}"
    if lo is None:
        return f"<= {hi}"
    return f"{'(' if lo_open else '['}{lo}, {hi}]"


def check_number(spec: ParamSpec, value: Any, where: str, integer: bool) -> float | int:
    """``value`` as a finite float (or int) within ``spec``'s range, else ParameterError."""
    unit, allowed = spec.unit, spec.allowed()
    if isinstance(value, str):  # PyYAML (YAML 1.1) reads "3.0e5" as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where} = {value!r}: expected a number [{unit}], "
                             f"allowed {allowed}")
    if not math.isfinite(float(value)):
        raise ParameterError(f"{where} = {value!r} [{unit}] is not finite; allowed {allowed}")
    if integer and not float(value).is_integer():
        raise ParameterError(f"{where} = {value!r}: expected an integer [{unit}], "
                             f"allowed {allowed}")
    lo, hi = spec.lo, spec.hi
    too_low = lo is not None and (value <= lo if spec.lo_open else value < lo)
    too_high = hi is not None and value > hi
    if too_low or too_high:
        raise ParameterError(f"{where} = {value!r} [{unit}] is out of range; allowed {allowed}")
    return int(value) if integer else float(value)


def check_choice(spec: ParamSpec, value: Any, where: str) -> str:
    """``value`` as a string among ``spec``'s choices (if it has any), else ParameterError."""
    if not isinstance(value, str):
        raise ParameterError(f"{where} = {value!r}: expected a string"
                             + (f", allowed {spec.allowed()}" if spec.choices else ""))
    if spec.choices and value not in spec.choices:
        raise ParameterError(f"{where} = {value!r}: allowed {spec.allowed()}")
    return value


Check = Callable[[dict[str, Any]], None]   # a check across parameters: raises ParameterError


def validate(specs: Iterable[ParamSpec], values: Mapping[str, Any],
             checks: Iterable[Check] = ()) -> dict[str, Any]:
    """Every parameter of ``specs``: the given value checked and converted, else its default.
    Unknown names and missing required ones are refused; then each of ``checks`` (relations
    between parameters) runs on the complete set."""
    specs = tuple(specs)
    by_name = {s.name: s for s in specs}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ParameterError(f"unknown parameter(s) {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(by_name))}")
    out: dict[str, Any] = {}
    for spec in specs:
        if spec.name in values:
            out[spec.name] = spec.check(values[spec.name])
        elif spec.required:
            constrained = spec.choices or spec.lo is not None or spec.hi is not None
            raise ParameterError(f"{spec.name} is missing: a required parameter "
                                 f"[{spec.unit}]" + (f", allowed {spec.allowed()}"
                                                     if constrained else ""))
        else:
            out[spec.name] = spec.default
    for check in checks:
        check(out)
    return out


def defaults(specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """name -> default of every parameter that has one."""
    return {s.name: s.default for s in specs if not s.required}


# --- parameters as dataclass fields ---------------------------------------------------------
def param(default: Any, unit: str = "-", lo: float | None = None, hi: float | None = None,
          doc: str = "", choices: tuple[str, ...] = (), *, lo_open: bool = False) -> Any:
    """A dataclass field that carries its ParamSpec (``REQUIRED``: no default). A list or
    dict default is copied for every instance."""
    spec = ParamSpec("", default, unit, lo, hi, tuple(choices), doc, lo_open)
    meta = {META_KEY: spec}
    if default is REQUIRED:
        return dataclasses.field(metadata=meta)
    if isinstance(default, list | dict):
        return dataclasses.field(default_factory=lambda d=default: _copy(d), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _copy(value: Any) -> Any:
    if isinstance(value, list):
        return [_copy(v) for v in value]
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    return value


def field_spec(f: dataclasses.Field, hint: Any = None, name: str | None = None
               ) -> ParamSpec | None:
    """The ParamSpec of a dataclass field made by ``param()`` (None for a plain field),
    named ``name`` (default: the field's name), its kind from the annotation ``hint``."""
    spec = f.metadata.get(META_KEY)
    if spec is None:
        return None
    kind = spec.kind or (_kind_of_type(hint) if hint is not None else None)
    if hint is not None and _kind_of_type(hint) in ("double", "integer"):
        kind = _kind_of_type(hint)    # the annotation decides: 1 for an int, 1.0 for a float
    return dataclasses.replace(spec, name=f.name if name is None else name, kind=kind)


def specs_of(cls: type, prefix: str = "") -> tuple[ParamSpec, ...]:
    """The ParamSpecs of the ``param()`` fields of dataclass ``cls``, named ``prefix`` +
    field name; a field holding a dataclass is flattened (``prefix + field + "."``)."""
    hints = typing.get_type_hints(cls)
    out: list[ParamSpec] = []
    for f in dataclasses.fields(cls):
        tp, _ = strip_optional(hints[f.name])
        if dataclasses.is_dataclass(tp) and f.metadata.get(META_KEY) is None:
            out.extend(specs_of(tp, f"{prefix}{f.name}."))
            continue
        spec = field_spec(f, hints[f.name], prefix + f.name)
        if spec is not None:
            out.append(spec)
    return tuple(out)


def from_flat(cls: type, values: Mapping[str, Any], prefix: str = "") -> Any:
    """The dataclass ``cls`` from dotted values (``specs_of``'s names; what is not given
    keeps its default). Nested dataclass fields are built from their own dotted names."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        tp, _ = strip_optional(hints[f.name])
        key = prefix + f.name
        if dataclasses.is_dataclass(tp) and f.metadata.get(META_KEY) is None:
            kwargs[f.name] = from_flat(tp, values, key + ".")
        elif key in values:
            kwargs[f.name] = values[key]
    return cls(**kwargs)


def check_fields(instance: Any, prefix: str = "") -> None:
    """Check every ``param()`` field of a dataclass instance against its ParamSpec and store
    the converted value (for a frozen dataclass too): call it from ``__post_init__``."""
    hints = typing.get_type_hints(type(instance))
    for f in dataclasses.fields(instance):
        spec = field_spec(f, hints[f.name], prefix + f.name)
        if spec is not None and spec.kind is not None:
            object.__setattr__(instance, f.name, spec.check(getattr(instance, f.name)))


# --- documentation --------------------------------------------------------------------------
def _format_default(spec: ParamSpec) -> str:
    value = spec.default
    if spec.required:
        return "(required)"
    if isinstance(value, str):
        return f"`{value}`" if value else '`""`'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "`[" + ", ".join(str(v) if not isinstance(v, str) else v for v in value) + "]`"
    return repr(value) if isinstance(value, float) else str(value)


def markdown_table(specs: Iterable[ParamSpec]) -> str:
    """The Markdown table of a parameter table (generated into the package READMEs)."""
    rows = ["| parameter | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for s in specs:
        allowed = s.allowed() if (s.choices or s.lo is not None or s.hi is not None) else ""
        rows.append(f"| `{s.name}` | {_format_default(s)} | {s.unit} | {allowed} | "
                    f"{s.doc.replace('|', '/')} |")
    return "\n".join(rows) + "\n"
