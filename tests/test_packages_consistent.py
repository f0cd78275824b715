"""Each src/ package is a ROS 2 package colcon would accept and pip installed (issue 2)."""
import ast
import importlib
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON_PACKAGES = ["vbs_uno", "vbs_sim", "vbs_drivers", "vbs_control", "vbs_bringup"]
VENV = Path(sys.prefix)


def _package_xml(name):
    root = ET.parse(ROOT / "src" / name / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3", f"{name}: package.xml format 3"
    return root


def _setup_call(name):
    tree = ast.parse((ROOT / "src" / name / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "setup":
            return {kw.arg: kw.value for kw in node.keywords}
    raise AssertionError(f"{name}/setup.py has no setup() call")


def _entry_points(name):
    eps = ast.literal_eval(_setup_call(name)["entry_points"])
    return dict(line.replace(" ", "").split("=", 1) for line in eps["console_scripts"])


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_ament_python_package_is_complete(name):
    xml = _package_xml(name)
    assert xml.findtext("name") == name
    assert xml.find("export/build_type").text == "ament_python"
    pkg = ROOT / "src" / name
    assert (pkg / "resource" / name).is_file(), "ament resource marker"
    assert (pkg / name / "__init__.py").is_file()
    cfg = (pkg / "setup.cfg").read_text()
    assert f"$base/lib/{name}" in cfg, "scripts go to lib/<pkg> so `ros2 run` finds them"
    setup_version = ast.literal_eval(_setup_call(name)["version"])
    assert setup_version == xml.findtext("version"), "setup.py and package.xml versions agree"


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_entry_points_resolve_and_are_installed(name):
    for exe, target in _entry_points(name).items():
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func)), target
        assert (VENV / "lib" / name / exe).is_file(), f"{exe} installed under lib/{name}"


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_declared_dependencies_cover_imported_ros_packages(name):
    declared = {e.text for e in _package_xml(name) if e.tag.endswith("depend")}
    ros_packages = {"rclpy", "rcl_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs",
                    "diagnostic_msgs", "std_srvs", "rosgraph_msgs", "action_msgs",
                    "builtin_interfaces",
                    "vbs_interfaces", "vbs_uno", "vbs_sim", "vbs_drivers", "vbs_control"}
    imported = set()
    for source in (ROOT / "src" / name / name).rglob("*.py"):
        for node in ast.walk(ast.parse(source.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split(".")[0])
    missing = (imported & ros_packages) - declared - {name}
    assert not missing, f"{name}/package.xml lacks <depend> on {sorted(missing)}"


def _imported_top_modules(source: Path) -> dict[str, int]:
    """Top-level module of every absolute import (function-level ones included) -> line."""
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(source.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.setdefault(alias.name.split(".")[0], node.lineno)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.setdefault(node.module.split(".")[0], node.lineno)
    return found


def test_vbs_uno_needs_only_the_standard_library():
    """The firmware's contract sits below every other package: the firmware Makefile runs its
    C-header generator with a bare python3, and vbs_sim and vbs_drivers both build on it.
    pyserial is allowed only where a serial port is opened (SimavrBoard.open_serial)."""
    allowed = set(sys.stdlib_module_names) | {"vbs_uno"}
    for source in (ROOT / "src" / "vbs_uno" / "vbs_uno").rglob("*.py"):
        imported = _imported_top_modules(source)
        optional = {"serial"} if source.name == "simavr.py" else set()
        extra = {m: line for m, line in imported.items() if m not in allowed | optional}
        assert not extra, f"{source.name} imports {extra} (module: line)"


def test_interface_package_lists_every_definition():
    xml = _package_xml("vbs_interfaces")
    assert xml.find("member_of_group").text == "rosidl_interface_packages"
    cmake = (ROOT / "src/vbs_interfaces/CMakeLists.txt").read_text()
    for kind in ("msg", "srv", "action"):
        for f in (ROOT / "src/vbs_interfaces" / kind).iterdir():
            assert f'"{kind}/{f.name}"' in cmake, f"{f.name} not in rosidl_generate_interfaces"
            module = importlib.import_module(f"vbs_interfaces.{kind}")
            assert hasattr(module, f.stem), f"vbs_interfaces.{kind}.{f.stem} not built"


def test_interfaces_import_without_environment(tmp_path):
    """The issue's check: no environment variables needed in the venv."""
    import subprocess

    code = ("from vbs_interfaces.msg import BallastCommand, UnoTelemetry, VehicleState; "
            "from vbs_interfaces.action import GoToDepth; from vbs_interfaces.srv import SetMode")
    out = subprocess.run([sys.executable, "-c", code], env={}, cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
