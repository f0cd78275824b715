"""colcon builds src/ as a ROS 2 workspace (issue 12): ``make colcon`` puts every node's
executable at build/colcon/install/lib/<package>/<executable>, where ``ros2 run`` looks, and a
node started from there, in that install's environment (``. install/setup.sh``), runs the
install's code and publishes.

One build serves the module (scripts/colcon_build.sh skips itself while src/ is unchanged;
a fresh clone builds once, about a minute on 2 cores).
"""
from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vbs_sim import topics

pytestmark = [pytest.mark.ros, pytest.mark.long]

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "build" / "colcon" / "install"
NAMESPACE = "/colcon_test"


def _entry_points(package: str) -> dict[str, str]:
    """executable -> module of a package's console scripts (its setup.py)."""
    tree = ast.parse((ROOT / "src" / package / "setup.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", "") == "setup")
    eps = ast.literal_eval(next(k.value for k in call.keywords if k.arg == "entry_points"))
    return {exe.strip(): target.split(":")[0].strip()
            for exe, target in (line.split("=", 1) for line in eps["console_scripts"])}


def _has_main(path: Path) -> bool:
    return any(isinstance(n, ast.FunctionDef) and n.name == "main"
               for n in ast.parse(path.read_text()).body)


def _node_modules() -> dict[str, str]:
    """Every node process of the workspace (a ``<pkg>/nodes/*_node.py`` with a ``main()``;
    not e.g. a node the launcher runs on a thread of its own): module -> package."""
    return {f"{path.parent.parent.name}.nodes.{path.stem}": path.parent.parent.name
            for path in sorted(ROOT.glob("src/*/*/nodes/*_node.py")) if _has_main(path)}


def _in_install_env(command: str) -> list[str]:
    """``command`` run by a shell that sourced the install's setup.sh first."""
    return ["bash", "-c", f". {INSTALL}/setup.sh && exec {command}"]


@pytest.fixture(scope="module")
def install() -> Path:
    build = subprocess.run([str(ROOT / "scripts" / "colcon_build.sh")], cwd=ROOT, text=True,
                           capture_output=True, timeout=900)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return INSTALL


def test_every_node_has_an_executable_where_ros2_run_looks(install):
    missing = []
    for module, package in _node_modules().items():
        exes = [exe for exe, target in _entry_points(package).items() if target == module]
        if not exes:
            missing.append(f"{module}: no console_scripts entry point in {package}/setup.py")
        for exe in exes:
            path = install / "lib" / package / exe
            if not (path.is_file() and os.access(path, os.X_OK)):
                missing.append(f"{module}: {path} missing or not executable")
            elif not path.read_text().startswith(f"#!{sys.prefix}"):
                missing.append(f"{path}: shebang is not this venv's python")
    assert not missing, "\n".join(missing)
    assert len(_node_modules()) >= 8


def test_the_install_environment_imports_the_installed_packages(install):
    code = ("import vbs_sim, vbs_interfaces.msg, vbs_bringup; "
            "print(vbs_sim.__file__); print(vbs_interfaces.msg.__file__); "
            "print(vbs_bringup.__file__)")
    out = subprocess.run(_in_install_env(f"{sys.executable} -c '{code}'"), cwd="/",
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    for line in out.stdout.split():
        assert Path(line).is_relative_to(install), line


def test_a_node_started_from_the_install_publishes(install, start_process, ros):
    """The plant, as `ros2 run vbs_sim plant` would start it, free-running at 20 Hz."""
    from vbs_interfaces.msg import VehicleState

    states = ros.collect(VehicleState, f"{NAMESPACE}/{topics.PLANT_STATE}")
    plant = start_process(_in_install_env(
        f"{install}/lib/vbs_sim/plant --ros-args -r __ns:={NAMESPACE} "
        "-p telemetry_rate_hz:=20.0 -p initial_depth_m:=3.0"), name="colcon-plant")
    assert plant.wait_for_output("plant ready", 60), plant.output()
    assert ros.wait_for(lambda: len(states) >= 5, 30), plant.output()
    assert abs(states[0].depth_m - 3.0) < 0.5, states[0]   # the initial depth given
    assert "Traceback" not in plant.output()
