"""The fault matrix (issue 10): its verdict, its cases, and the quick subset of ``make faults``
run for real, each judged by the plant's true depth: the plant alone in one launcher
(free-running sim time at a real-time factor: the water), the vehicle computer in another.

- the driver killed at 15 m on the descent: respawned, the vehicle is back under control.
(The vehicle computer killed, the firmware surfacing alone: tests/test_firmware_autonomy.py
on the compiled firmware; a killed recorder: tests/test_recorder_record.py; every case:
``make faults``.)
"""
import itertools
import math
import os

import numpy as np
import pytest
import yaml
from vbs_bringup.fault_matrix.cases import (
    FAULT,
    PHASES,
    mission_text,
    quick_cases,
    select,
)
from vbs_bringup.fault_matrix.judge import CONTROL_WINDOW_S, judge, under_control_at
from vbs_bringup.fault_matrix.report import write_table
from vbs_bringup.fault_matrix.runner import result_dict, run_case
from vbs_bringup.mission import load_mission

RATED_M = 60.0


def _domains():
    """ROS domains for the cases, one each (a killed process lingers in its domain's DDS
    graph for a while): VBS_FAULT_DOMAINS ("180-182"), else the ones after the suite's own."""
    spec = os.environ.get("VBS_FAULT_DOMAINS")
    if spec:
        lo, _, hi = spec.partition("-")
        return itertools.cycle(range(int(lo), int(hi or lo) + 1))
    base = int(os.environ.get("ROS_DOMAIN_ID", "100"))
    return itertools.cycle([(base + k) % 233 for k in (1, 2, 3)])


DOMAINS = _domains()


@pytest.fixture
def worker_domain():
    return next(DOMAINS)


def _series(t0=0.0, t1=200.0, dt=0.1, depth=lambda t: 30.0 + 0 * t):
    t = np.arange(t0, t1, dt)
    return t, depth(t)


def test_the_verdict_reads_the_true_depth():
    t, d = _series(depth=lambda t: np.where(t < 50, 30.0 + 0.1 * t, 35.0 - 0.5 * (t - 50)))
    ts, ref = t.copy(), np.full_like(t, 10.0)          # the controller wants 10 m: never there
    v = judge(t, d, ts, ref, t_fault=20.0, t_back=None, bag_ok=True)
    assert v.depth_at_fault_m == pytest.approx(32.0) and v.max_depth_m == pytest.approx(35.0)
    assert v.outcome == "surfaced" and v.outcome_after_s == pytest.approx(30 + 69.0, abs=0.2)
    assert v.passed
    deep = judge(t, d + 30.0, ts, ref, t_fault=20.0, t_back=None, bag_ok=False, bag_why="x")
    assert not deep.passed and "passed the rated 60 m" in deep.why and "bag: x" in deep.why


def test_under_control_needs_a_window_of_tracking_after_the_node_is_back():
    t, d = _series(depth=lambda t: 30.0 + 0 * t)
    ref = np.full_like(t, 30.0)
    assert under_control_at(t, d, t, ref, start_s=40.0) == pytest.approx(40.0)
    gap = (t < 60) | (t > 65)                          # the controller silent for 5 s
    at = under_control_at(t, d, t[gap], ref[gap], start_s=50.0)
    assert at == pytest.approx(65.1, abs=0.11)
    v = judge(t, d, t, ref, t_fault=30.0, t_back=45.0, bag_ok=True)
    assert v.outcome == "under control" and v.outcome_after_s == pytest.approx(15.0, abs=0.11)
    short = under_control_at(t, d, t, ref, start_s=200.0 - CONTROL_WINDOW_S / 2)
    assert short is None
    idle = np.where(t < 120.0, 0, 1)          # a respawned controller idle until 120 s
    assert under_control_at(t, d, t, ref, start_s=50.0, mode=idle) == pytest.approx(120.0)


def test_a_case_that_never_reached_its_trigger_fails():
    t, d = _series()
    v = judge(t, d, t, d, t_fault=math.inf, t_back=None, bag_ok=True)
    assert not v.passed and v.outcome == "not reached"


def test_the_matrix_covers_every_kill_and_fault_at_every_phase():
    cases = select(["kill", "fault", "split", "hil"])
    names = [c.name for c in cases]
    assert len(names) == len(set(names)) == 5 * 4 + 5 * 4 + 5 + 1
    for target in ("driver", "depth_controller", "recorder", "mission", "vehicle"):
        assert all(f"kill-{target}-{p}" in names for p in PHASES)
    assert {"split-vehicle-15m", "split-vehicle-50m", "hil-vehicle-40m"} <= set(names)
    with pytest.raises(ValueError, match="unknown group"):
        select(["kills"])


def test_a_fault_case_mission_is_a_valid_mission_with_its_schedule(tmp_path):
    case = next(c for c in select(["fault"]) if c.target == "sensor_freeze"
                and c.phase == "hold60")
    path = tmp_path / "m.yaml"
    path.write_text(mission_text(case))
    mission = load_mission(path)
    assert [leg.depth_m for leg in mission.legs] == [30.0, 60.0, 0.0]
    (item,) = mission.faults
    assert case.group == FAULT and item.fault.kind == "sensor_freeze"
    assert item.trigger == PHASES["hold60"]


def test_the_table_says_how_it_was_measured(tmp_path):
    r = {"case": "kill-driver-descent", "group": "kill", "target": "driver",
         "phase": "descent", "trigger": "at 15 m descending", "depth_at_fault_m": 15.0,
         "max_depth_m": 32.05, "outcome": "under control", "outcome_after_s": 13.4,
         "passed": True, "why": "", "bag": "1 file(s), to 0.0 s before", "notes": "",
         "shm_errors": 0}
    write_table([r, {**r, "case": "x", "passed": False, "why": "passed the rated 60 m"}],
                tmp_path / "t.md", "python -m vbs_bringup.fault_matrix --groups quick", 5.0)
    text = (tmp_path / "t.md").read_text()
    assert "`python -m vbs_bringup.fault_matrix --groups quick`" in text
    assert "1 of 2 cases pass" in text and "| 32.05 | under control +13 s |" in text
    assert "**no**: passed the rated 60 m" in text


# `make test-long` (and `make faults`, the whole matrix); `make test` keeps the kills of
# tests/test_supervision.py, test_driver_recovery.py and test_recorder_record.py
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.long
@pytest.mark.parametrize("case", quick_cases(), ids=lambda c: c.name)
def test_quick_fault_matrix_case(case, tmp_path, worker_domain):
    r = result_dict(run_case(case, tmp_path, worker_domain, rtf=5.0))
    (tmp_path / "result.txt").write_text(yaml.safe_dump(r))
    assert r["t_fault_s"] is not None, f"never reached the trigger: {r}"
    assert r["max_depth_m"] <= RATED_M, r
    assert r["passed"], r
    assert r["outcome"] == "under control", r
    assert r["shm_errors"] == 0, f"shared-memory errors in the logs: {r['run_dir']}"
