"""The launcher starts, watches and always stops its node processes (issue 4), and starts
nothing when its input is bad (issue 10): parameters, keys and the mission are checked first."""
import os
import signal
import sys
import time

import pytest
from vbs_bringup.launcher import build_parameters, checked_parameters, node_specs, parse_args
from vbs_bringup.mission import MissionError, load_mission
from vbs_bringup.processes import pids_with

pytestmark = pytest.mark.ros


def _wait_gone(marker: str, timeout_s: float = 10.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and pids_with(marker):
        time.sleep(0.1)
    return pids_with(marker)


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
    assert len(pids_with(marker)) == 2, "plant and driver run with the run's params"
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


BAD_MISSION = """name: too_deep
tolerance_m: 0.5
legs:
  - {depth_m: 30.0, hold_s: 10.0}
  - {depth_m: 75.0, hold_s: 10.0}
"""


@pytest.mark.parametrize("case", ["out_of_range", "unknown_key", "bad_mission"])
def test_bad_input_is_one_line_exit_2_and_no_run_folder(start_process, tmp_path, case):
    mission = tmp_path / "too_deep.yaml"
    mission.write_text(BAD_MISSION)
    extra, words = {
        "out_of_range": (["-p", "plant.initial_depth_m:=900"], ["plant", "initial_depth_m",
                                                                "900", "[m]", "200.0"]),
        "unknown_key": (["-p", "driver.valve_settle_s:=0.1"], ["driver", "valve_settle_s",
                                                               "known:", "limits.valve_settle_s"]),
        "bad_mission": (["--mission", str(mission)], [str(mission), "leg 2", "depth_m", "75.0",
                                                      "[m]", "[0.0, 60.0]"]),
    }[case]
    runs = tmp_path / "runs"
    p = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--runs-dir", str(runs),
                       "--no-summary", *extra], name=f"bad-{case}")
    assert p.proc.wait(timeout=60) == 2, p.output()
    out = p.output()
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in out, out
    assert "configuration error" in lines[0] and all(w in lines[0] for w in words), out
    assert not runs.exists(), "no run folder for a refused run"


def test_checked_parameters_convert_integers_and_flatten_params_files(tmp_path):
    extra = tmp_path / "extra.yaml"
    extra.write_text("/**/driver:\n  ros__parameters:\n    limits:\n      valve_settle_s: 0\n")
    args = parse_args(["--params-file", str(extra), "-p", "plant.initial_water_mass_kg:=-1",
                       "-p", "depth_controller.hold.band_m:=1", "-p", "seed:=3"])
    params = checked_parameters(args, node_specs(args, ["plant", "driver", "depth_controller"]),
                                tmp_path)
    plant = params["/**/plant"]["ros__parameters"]
    assert plant["initial_water_mass_kg"] == -1.0 and type(plant["initial_water_mass_kg"]) is float
    driver = params["/**/driver"]["ros__parameters"]
    assert driver["limits.valve_settle_s"] == 0.0 and type(driver["limits.valve_settle_s"]) is float
    assert params["/**/depth_controller"]["ros__parameters"]["hold.band_m"] == 1.0
    assert params["/**"]["ros__parameters"]["seed"] == 3
    assert not (tmp_path / "params.yaml").exists(), "checking creates nothing"


@pytest.mark.parametrize("legs, words", [
    ("  - {depth_m: 3.0}", ["leg 1", "hold_s is missing", "[s]"]),
    ("  - {depth_m: 3.0, hold: 2.0}", ["leg 1", "unknown parameter(s) hold", "hold_s"]),
    ("  - {depth_m: 3.0, hold_s: 2.0}\n  - {depth_m: -1, hold_s: 0}",
     ["leg 2", "depth_m = -1 [m] is out of range", "[0.0, 60.0]"]),
    ("  - {depth_m: deep, hold_s: 2.0}", ["leg 1", "depth_m = 'deep': expected a number [m]"]),
])
def test_a_bad_mission_file_is_refused_naming_file_leg_key_and_range(tmp_path, legs, words):
    path = tmp_path / "m.yaml"
    path.write_text(f"name: m\nlegs:\n{legs}\n")
    with pytest.raises(MissionError) as err:
        load_mission(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{path}: ")
    assert all(w in message for w in words), message
