"""The layers of the workspace hold (issue 13), with function-level imports counted.

vbs_uno (the Arduino Uno unit, standard library only) at the bottom, vbs_sim above it,
vbs_control and vbs_drivers beside each other above vbs_sim (neither imports the other),
vbs_bringup on top; vbs_interfaces holds messages only and any package may use them. And no
two modules import each other, directly or through others: a function-local import does not
hide a cycle from this test.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
MESSAGES = "vbs_interfaces"
# package -> the workspace packages it may import (besides itself and the messages)
ALLOWED = {
    "vbs_uno": set(),
    "vbs_sim": {"vbs_uno"},
    "vbs_control": {"vbs_sim", "vbs_uno"},
    "vbs_drivers": {"vbs_sim", "vbs_uno"},
    "vbs_bringup": {"vbs_sim", "vbs_uno", "vbs_control", "vbs_drivers"},
}
PACKAGES = [p for p in ALLOWED if (SRC / p / p / "__init__.py").is_file()]


def _modules() -> dict[str, Path]:
    """Every Python module of the workspace packages: dotted name -> file."""
    out = {}
    for pkg in PACKAGES:
        root = SRC / pkg
        for path in (root / pkg).rglob("*.py"):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, int]]:
    """(imported workspace module, line) for every import statement of a module, at any
    depth (function bodies included); ``from pkg import sub`` counts as ``pkg.sub``."""
    is_package = path.name == "__init__.py"
    here = name.split(".") if is_package else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here[: len(here) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                       for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in MODULES:       # a name inside a module
                target = target.rpartition(".")[0]
            if target:
                found.append((target, node.lineno))
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


@pytest.mark.parametrize("package", PACKAGES)
def test_package_imports_only_the_layers_below(package):
    allowed = ALLOWED[package] | {package, MESSAGES}
    breaches = sorted({f"{MODULES[name].relative_to(SRC)}:{line} imports {target}"
                       for name, imports in GRAPH.items() if name.split(".")[0] == package
                       for target, line in imports if target.split(".")[0] not in allowed})
    assert not breaches, "layer breach:\n" + "\n".join(breaches)


def test_no_import_cycle_between_modules():
    edges = {name: {t for t, _ in imports if t != name} for name, imports in GRAPH.items()}
    state: dict[str, int] = {}          # 1 on the current path, 2 done
    cycles = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(path[path.index(nxt):] + [node, nxt]))
            elif nxt not in state:
                visit(nxt, path + [node])
        state[node] = 2

    for name in sorted(edges):
        if name not in state:
            visit(name, [])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_scan_sees_function_level_and_relative_imports(tmp_path):
    """The scan itself: imports inside a function body and relative ones are found."""
    module = tmp_path / "probe.py"
    module.write_text("def f():\n    from vbs_sim.pump import pump_model\n"
                      "    from .heave import HeaveParams\n    from . import tank\n")
    found = {target for target, _ in _imports("vbs_sim.probe", module)}
    assert found == {"vbs_sim.pump", "vbs_sim.heave", "vbs_sim.tank"}
