"""The launcher starts, watches and always stops its node processes (issue 4)."""
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from vbs_bringup.launcher import build_parameters, parse_args

pytestmark = pytest.mark.ros


def _processes_with(marker: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if marker in (entry / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(entry.name))
            except OSError:
                pass
    return pids


def _wait_gone(marker: str, timeout_s: float = 10.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and _processes_with(marker):
        time.sleep(0.1)
    return _processes_with(marker)


@pytest.mark.parametrize("how", ["SIGINT", "SIGKILL"])
def test_no_node_outlives_the_launcher(start_process, tmp_path, how):
    """Ctrl-C shuts the graph down cleanly; a SIGKILLed launcher takes its nodes with it
    (they get SIGTERM through PR_SET_PDEATHSIG)."""
    run = f"life-{how}"
    launcher = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--real-time",
                              "--nodes", "plant,driver", "--runs-dir", str(tmp_path),
                              "--run-name", run, "--no-summary"], name=run)
    assert launcher.wait_for_output("driver ready", 40), launcher.output()
    marker = str(tmp_path / run / "params.yaml")
    assert len(_processes_with(marker)) == 2, "plant and driver run with the run's params"
    os.kill(launcher.proc.pid, getattr(signal, how))
    code = launcher.proc.wait(timeout=30)
    assert _wait_gone(marker) == []
    if how == "SIGINT":
        assert code == 130 and "graph stopped" in launcher.output()


def test_unknown_node_is_refused(start_process, tmp_path):
    p = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--nodes", "plant,sonar",
                       "--runs-dir", str(tmp_path)], name="bad-nodes")
    assert p.proc.wait(timeout=30) == 2
    assert "sonar" in p.output()


def test_overrides_and_modes_reach_the_params_file(tmp_path):
    args = parse_args(["--real-time", "-p", "plant.initial_depth_m:=5.0", "-p", "seed:=3",
                       "--backend", "hil"])
    params = build_parameters(args, tmp_path)
    assert params["/**"]["ros__parameters"]["use_sim_time"] is False
    assert params["/**/plant"]["ros__parameters"]["initial_depth_m"] == 5.0
    assert params["/**"]["ros__parameters"]["seed"] == 3
    driver = params["/**/driver"]["ros__parameters"]
    assert driver["backend"] == "serial" and driver["port"] == str(tmp_path / "uno.pty")
    assert driver["calibration_file"] == str(tmp_path / "calibration.yaml")
