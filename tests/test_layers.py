"""The layers of the workspace hold (issue 13), with function-level imports counted.

vbs_uno (the Arduino Uno unit, standard library only) at the bottom, vbs_sim above it,
vbs_control and vbs_drivers beside each other above vbs_sim (neither imports the other),
vbs_bringup on top; vbs_interfaces holds messages only and any package may use them. And no
two modules import each other, directly or through others: a function-local import does not
hide a cycle from this test. rclpy and the ROS messages only in the node layer (``nodes/``);
each package.xml names exactly the workspace packages its code imports; an import inside a
function is only ever an optional third-party dependency, said so; no module over 450 lines.
"""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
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


# --- the node layer, the package manifests, function-level imports, module size -------------
WORKSPACE = sorted(p.name for p in SRC.iterdir() if (p / "package.xml").is_file())
BENCH = SRC.parent / "bench"
MAX_MODULE_LINES = 450
OPTIONAL_MARK = "# optional dependency:"


def _is_ros_module(top: str) -> bool:
    """rclpy and the ROS message/service packages (vbs_interfaces included)."""
    return (top in ("rclpy", "rcl_interfaces", "builtin_interfaces", MESSAGES)
            or top.endswith(("_msgs", "_srvs")))


def _top_level_imports(path: Path) -> list[tuple[str, int]]:
    """(top-level module, line) of every absolute import of a file, at any depth."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(a.name.split(".")[0], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.module.split(".")[0], node.lineno))
    return found


def test_rclpy_and_messages_are_imported_only_in_the_node_layer():
    """Physics, estimation, control, protocol, bag tools, launcher: plain Python. Only the
    modules under a package's nodes/ adapt them to ROS."""
    breaches = sorted(f"{path.relative_to(SRC)}:{line} imports {top}"
                      for name, path in MODULES.items() if ".nodes." not in f".{name}."
                      for top, line in _top_level_imports(path) if _is_ros_module(top))
    assert not breaches, "ROS outside nodes/:\n" + "\n".join(breaches)


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_exactly_the_workspace_packages_it_imports(package):
    root = ET.parse(SRC / package / "package.xml").getroot()
    declared = {e.text.strip() for e in root if e.tag.endswith("depend")} & set(WORKSPACE)
    imported = {top for path in (SRC / package / package).rglob("*.py")
                for top, _ in _top_level_imports(path) if top in WORKSPACE} - {package}
    assert declared == imported, (f"{package}/package.xml: missing {sorted(imported - declared)}"
                                  f", not imported {sorted(declared - imported)}")


def _function_level_imports(path: Path) -> list[tuple[str, int]]:
    """(top-level module, line) of the imports inside function bodies."""
    found = []
    for fn in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    found += [(a.name.split(".")[0], node.lineno) for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    found.append(((node.module or ".").split(".")[0] if not node.level
                                  else ".", node.lineno))
    return sorted(set(found))


def test_function_level_imports_are_only_optional_third_party_dependencies():
    """An import inside a function hides a cycle or a layer breach unless it is a heavy or
    optional third-party dependency (pyserial, matplotlib, gsw, rich) used there only, said
    so with ``# optional dependency: ...`` on the line. Standard library and workspace
    modules are imported at the top."""
    files = [*MODULES.values(), *BENCH.glob("*.py")]
    first_party = set(WORKSPACE) | {"."}
    bad = []
    for path in files:
        lines = path.read_text().splitlines()
        for top, line in _function_level_imports(path):
            if top in first_party or top in sys.stdlib_module_names:
                bad.append(f"{path.relative_to(SRC.parent)}:{line} imports {top} in a function")
            elif OPTIONAL_MARK not in lines[line - 1]:
                bad.append(f"{path.relative_to(SRC.parent)}:{line} imports {top} in a function "
                           f"without '{OPTIONAL_MARK} ...'")
    assert not bad, "\n".join(bad)


def test_no_src_module_is_over_450_lines():
    long = sorted(f"{path.relative_to(SRC)}: {n} lines" for path in MODULES.values()
                  if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES)
    assert not long, "split by concept:\n" + "\n".join(long)


def test_the_scans_see_what_they_look_for(tmp_path):
    """The function-level and ROS scans themselves, on a probe file."""
    module = tmp_path / "probe.py"
    module.write_text("import rclpy\n\ndef f():\n    import json\n"
                      "    import serial  # optional dependency: a port\n"
                      "    from . import tank\n")
    assert _function_level_imports(module) == [(".", 6), ("json", 4), ("serial", 5)]
    assert [top for top, _ in _top_level_imports(module) if _is_ros_module(top)] == ["rclpy"]
