"""Bag analysis on a closed-loop run: legs, metrics equal to the ones computed live by the
closed loop (vbs_bringup.closed_loop, same samples), figures and the report."""
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from vbs_bringup.analyze import analyze
from vbs_bringup.analyze import main as analyze_main
from vbs_bringup.bag.analysis import (
    Run,
    leg_table,
    load_run,
    segment_legs,
    valve_openings,
    valve_signals,
)
from vbs_bringup.bag.schema import message_definition
from vbs_bringup.bag.writer import BagWriter
from vbs_bringup.closed_loop import Scenario, run_scenario

NS = "/vbs"
TYPES = {"plant/state": "vbs_interfaces/msg/VehicleState",
         "plant/tank": "vbs_interfaces/msg/TankState",
         "valves/command": "vbs_interfaces/msg/ValveCommand",
         "pump/command": "vbs_interfaces/msg/PumpCommand",
         "controller/status": "vbs_interfaces/msg/ControllerStatus"}


@pytest.fixture(scope="module")
def live_run():
    # a short dive 0 -> 5 m and a 20 s hold: ~2 s of CPU
    return run_scenario(Scenario("dive5", 0.0, 5.0, hold_s=20.0))


def _store():
    store = get_typestore(Stores.ROS2_JAZZY)
    for t in TYPES.values():
        d = message_definition(t)
        store.register(get_types_from_msg(d.text, d.type_name))
    return store


def _write_run_bag(path, run):
    """The scenario's samples as the graph's topics, stamped in simulated time."""
    store = _store()
    T = store.types
    energy = np.concatenate([[0.0], np.cumsum(np.diff(run.t_s) * 0.5 * (
        run.pump_power_w[1:] + run.pump_power_w[:-1]))])
    with BagWriter(path) as w:
        for rel, type_name in TYPES.items():
            w.add_topic(f"{NS}/{rel}", type_name)
        for i, t in enumerate(run.t_s):
            t_ns = int(round(t * 1e9))
            header = T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](
                *divmod(t_ns, 10**9)), "vbs")
            msgs = {
                "plant/state": T["vbs_interfaces/msg/VehicleState"](
                    header, run.depth_m[i], run.true_velocity_mps[i], 0.0,
                    run.net_buoyancy_kg[i], 40.0, 1025.0, 101325.0 + 1025 * 9.81 * run.depth_m[i],
                    run.pump_power_w[i], energy[i], 0.0, False, False, False),
                "plant/tank": T["vbs_interfaces/msg/TankState"](
                    header, run.water_mass_kg[i], run.water_mass_kg[i] / 1025.0, 0.5, 2e-3,
                    run.tank_pressure_pa[i], 0.0, False, False, False),
                "valves/command": T["vbs_interfaces/msg/ValveCommand"](
                    header, bool(run.fill_valve[i] > 0.5), bool(run.drain_valve[i] > 0.5), 0, False),
                "pump/command": T["vbs_interfaces/msg/PumpCommand"](
                    header, 1 if run.pump_power_w[i] > 0 else 0,
                    12.0 if run.pump_power_w[i] > 0 else 0.0, 0),
                "controller/status": T["vbs_interfaces/msg/ControllerStatus"](
                    header, "cascaded_pid", 1, run.setpoint_m[i], run.reference_m[i], 0.0,
                    run.est_depth_m[i], run.est_velocity_mps[i], 0.0,
                    run.est_depth_m[i] - run.setpoint_m[i], run.rate_cmd_kg_s[i], False,
                    "", 0, 0.0, 0.0),   # interfaces v2: phase, energy mode, no-return depth
            }
            for rel, msg in msgs.items():
                w.write(f"{NS}/{rel}", bytes(store.serialize_cdr(msg, TYPES[rel])), t_ns)
    return path


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory, live_run):
    return _write_run_bag(tmp_path_factory.mktemp("runs") / "dive5" / "bag", live_run)


def test_one_leg_with_the_scenario_setpoint(run_bag, live_run):
    legs = segment_legs(load_run(run_bag))
    assert len(legs) == 1 and legs[0].setpoint_m == live_run.setpoint_m[-1]


def test_bag_metrics_match_the_live_computation(run_bag, live_run):
    table = leg_table(load_run(run_bag), tolerance_m=live_run.metrics.tolerance_m)
    assert len(table) == 1
    row = table.iloc[0]
    live = live_run.metrics.as_dict()
    # same samples through the bag: only the ns quantization of the stamps differs, so the
    # metrics agree to ~1e-9 relative; 1e-6 leaves room for float summation order
    for key in ("arrival_time_s", "overshoot_m", "settling_time_s", "hold_rms_m",
                "final_error_m", "pump_energy_j", "max_tank_pressure_pa", "duration_s"):
        if math.isnan(live[key]):
            assert math.isnan(row[key]), key
        else:
            assert row[key] == pytest.approx(live[key], rel=1e-6, abs=1e-6), key
    assert row["valve_switchings"] == live["valve_switchings"]


def test_analyze_writes_metrics_figures_sidecars_and_report(run_bag, live_run, tmp_path):
    second = _write_run_bag(tmp_path / "again" / "bag", live_run)
    out = tmp_path / "out"
    result = analyze([str(run_bag), str(second)], str(out), csv=True, parquet=True)
    assert (out / "metrics.csv").read_text().count("\n") == 3  # header + one leg per run
    assert [f.name for f in result["figures"]] == ["dive5.png", "again.png", "overlay.png"]
    for f in result["figures"]:
        assert f.stat().st_size > 20_000  # a real rendered figure, not an empty canvas
    desc = json.loads((out / "dive5.json").read_text())
    labels = [(a["title"], a["ylabel"]) for a in desc["axes"]]
    assert ("Depth and setpoint", "depth [m]") in labels
    assert ("Heave velocity (+ down)", "w [m/s]") in labels
    assert ("Tank air pressure vs sea pressure", "absolute pressure [kPa]") in labels
    assert ("Valve states", "open (1) / closed (0)") in labels
    assert ("", "energy [kJ]") in labels and ("", "net buoyancy dB [kg] (+ heavy)") in labels
    depth_axis = next(a for a in desc["axes"] if a["title"] == "Depth and setpoint")
    assert {ln["label"] for ln in depth_axis["lines"]} >= {"setpoint", "depth (state.depth_m)"}
    assert all(ln["points"] > 100 for ln in depth_axis["lines"])
    overlay = json.loads((out / "overlay.json").read_text())
    assert {ln["label"] for ln in overlay["axes"][0]["lines"]} >= {"dive5", "again"}
    html = (out / "report.html").read_text()
    assert "<table" in html and 'src="dive5.png"' in html and 'src="overlay.png"' in html
    assert (out / "dive5" / "tables" / "vbs__plant__state.csv").exists()
    assert (out / "dive5" / "tables" / "vbs__plant__state.parquet").exists()


def test_analyze_cli_defaults_to_analysis_next_to_the_bag(run_bag, capsys):
    assert analyze_main([str(run_bag.parent)]) == 0
    assert (run_bag.parent / "analysis" / "metrics.csv").exists()
    assert "Per-leg metrics" in capsys.readouterr().out


def test_analyze_cli_refuses_a_missing_bag(tmp_path, capsys):
    assert analyze_main([str(tmp_path / "nope")]) == 1
    assert "no such file" in capsys.readouterr().err


def test_timed_pulses_count_as_valve_openings_even_when_their_idle_shares_the_stamp():
    """The driver writes a timed valve pulse (the Uno's O) as its command and, in the same
    frame, the idle after it: held as plain states the pulse vanished from the edge count.
    A pump pulse (U) opens its direction's valve for the pulse and the settle phases; two
    pulses in consecutive frames (a proof's refill, then the step it held back) are two
    openings, though sampled at the frame rate they look like one."""
    t = np.round(np.arange(0.0, 10.0, 0.1), 1)
    valves = pd.DataFrame({"t_s": [0.0, 2.0, 2.0, 2.3, 2.3, 6.0, 7.0],
                           "fill_valve_open": [False, True, False, True, False, True, False],
                           "drain_valve_open": [False] * 7,
                           "pulse_ms": [0, 270, 0, 80, 0, 0, 0]})
    pump = pd.DataFrame({"t_s": [0.0, 4.0, 4.1], "direction": [0, -1, 0],
                         "voltage_v": [0.0, 9.0, 0.0], "pulse_ms": [0, 171, 0]})
    run = Run("pulses", Path("."), "/vbs", 0.0, series={"valves": valves, "pump": pump})
    fill, drain = valve_openings(run)
    np.testing.assert_allclose(fill, [[2.0, 2.27], [2.3, 2.38], [6.0, 7.0]])
    np.testing.assert_allclose(drain, [[4.0, 4.271]])        # 171 ms + 2 x 50 ms settle
    f, d = valve_signals(run, t)
    assert f[t == 2.0] == 1 and f[t == 2.3] == 1 and f[t == 2.4] == 0
    assert d[t == 4.2] == 1 and d[t == 4.3] == 0
