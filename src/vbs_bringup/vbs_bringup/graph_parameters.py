"""A graph's parameters checked before anything starts (no ROS): every value of a ROS
params-file structure (``{scope: {"ros__parameters": {...}}}``, scopes like ``/**``,
``/**/plant``, ``/vbs/driver``) against the parameter table of each node it reaches.

``check_graph_parameters(params, nodes, namespace)`` returns the structure with every value
converted (``-1`` for a float parameter becomes ``-1.0``) and nested mappings flattened to
the dotted names the nodes declare, or raises ``GraphParameterError`` (one line naming the
node, the key, the value, its unit and what is allowed). A key in a node's own scope that
the node does not have is refused with its known keys; a key in a wildcard scope must be a
parameter of some node of the graph. Then each node's checks across parameters run on the
values it will get.
"""
from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from vbs_sim.parameters import Check, ParameterError, ParamSpec, validate

PARAMS_KEY = "ros__parameters"
# declared by rclpy itself in every node
BUILTIN: tuple[ParamSpec, ...] = (
    ParamSpec("use_sim_time", False, doc="follow /clock (rclpy's own parameter)"),)


class GraphParameterError(ParameterError):
    """A parameter of the graph that no node would accept; the message names node and key."""


@dataclass(frozen=True)
class NodeTable:
    """What the check needs of one node: its name and its parameter table."""
    name: str
    parameters: tuple[ParamSpec, ...]
    checks: tuple[Check, ...] = ()

    def spec(self, key: str) -> ParamSpec | None:
        return next((s for s in self.parameters + BUILTIN if s.name == key), None)


def flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings -> dotted names, as ROS reads a params file."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def scope_pattern(scope: str) -> re.Pattern[str]:
    """The node names a params-file scope matches: ``/**`` any number of tokens, ``*`` one
    token (a scope without a leading ``/`` is taken from the root)."""
    tokens = [t for t in scope.strip().split("/") if t]
    regex = ""
    for token in tokens:
        if token == "**":
            regex += "(/[^/]+)*"
        else:
            regex += "/" + re.escape(token).replace(r"\*", "[^/]*")
    return re.compile(regex + "$")


def _is_wildcard(scope: str) -> bool:
    last = [t for t in scope.split("/") if t][-1:] or ["**"]
    return "*" in last[0]


def check_graph_parameters(params: Mapping[str, Any], nodes: Sequence[NodeTable],
                           namespace: str, graph: Iterable[NodeTable] = ()
                           ) -> dict[str, Any]:
    """``params`` checked for the ``nodes`` about to start under ``namespace``; ``graph``:
    every node the graph could have (a wildcard key must belong to one of them)."""
    graph = tuple(graph) or tuple(nodes)
    known_anywhere = {s.name for n in graph for s in n.parameters + BUILTIN}
    node_names = {n.name for n in graph}
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    out: dict[str, Any] = {}
    given: dict[str, dict[str, Any]] = {n.name: {} for n in nodes}   # what each node gets
    for scope, body in params.items():
        if not isinstance(body, Mapping) or not isinstance(body.get(PARAMS_KEY, {}), Mapping):
            raise GraphParameterError(f"scope {scope!r}: expected {{{PARAMS_KEY}: {{...}}}}")
        values = flatten(body.get(PARAMS_KEY) or {})
        pattern = scope_pattern(str(scope))
        targets = [n for n in nodes if pattern.match(f"{ns}/{n.name}")]
        wildcard = _is_wildcard(str(scope))
        if not targets and not wildcard:    # a node not started here: its keys still checked
            targets = [n for n in graph if pattern.match(f"{ns}/{n.name}")]
        last = [t for t in str(scope).split("/") if t][-1:]
        if not wildcard and last and last[0] not in node_names:
            raise GraphParameterError(f"scope {scope!r} names no node of the graph; nodes: "
                                      f"{', '.join(sorted(node_names))}")
        converted: dict[str, Any] = {}
        for key, value in values.items():
            owners = [n for n in targets if n.spec(key) is not None]
            if not owners:
                if not wildcard and targets:
                    node = targets[0]
                    raise GraphParameterError(
                        f"{node.name}: unknown parameter {key} = {value!r}; known: "
                        f"{', '.join(sorted(s.name for s in node.parameters + BUILTIN))}")
                if key not in known_anywhere:
                    raise GraphParameterError(
                        f"unknown parameter {key} = {value!r} (scope {scope}): no node of the "
                        f"graph has it")
                converted[key] = value
                continue
            results = []
            for node in owners:
                try:
                    results.append(node.spec(key).check(value))
                except ParameterError as exc:
                    raise GraphParameterError(f"{node.name}: {exc}") from None
                if node.name in given:
                    given[node.name][key] = results[-1]
            converted[key] = results[0] if all(r == results[0] and type(r) is type(results[0])
                                               for r in results) else value
        out[scope] = {**body, PARAMS_KEY: converted}
    for node in nodes:
        values = {k: v for k, v in given[node.name].items() if k not in {s.name for s in BUILTIN}}
        try:
            validate(node.parameters, values, node.checks)
        except ParameterError as exc:
            raise GraphParameterError(f"{node.name}: {exc}") from None
    return out


def node_values(params: Mapping[str, Any], node: str, namespace: str) -> dict[str, Any]:
    """The flat values the node ``node`` gets from ``params`` (later scopes win)."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    out: dict[str, Any] = {}
    for scope, body in params.items():
        if scope_pattern(str(scope)).match(f"{ns}/{node}"):
            out.update(flatten((body or {}).get(PARAMS_KEY) or {}))
    return out
