"""Bad input never starts anything (issue 10) and one convention for parameters (issue 13).

Every node, started as a real process with real rclpy, refuses an out-of-range value and a
wrong-typed value in one line naming the parameter, with exit status 2 and no traceback; a
float parameter given an integer (``-1``, ``3``) gets -1.0 / 3.0. The ParamSpec rules
themselves, and every table's defaults pass their own checks.
"""
from __future__ import annotations

import importlib

import pytest
from vbs_sim.parameters import ParameterError, ParamSpec, specs_of, validate

pytestmark = pytest.mark.ros

# node module, its table, (key, out-of-range value), (key, wrong-typed value), extra args
NODES = {
    "plant": ("vbs_sim.nodes.plant_node", "vbs_sim.nodes.plant_params",
              ("telemetry_rate_hz", "500.0"), ("telemetry_rate_hz", "fast"), []),
    "hil_plant": ("vbs_drivers.nodes.hil_plant_node", "vbs_drivers.nodes.hil_plant_params",
                  ("boot_delay_s", "99.0"), ("emulator_report_ms", "often"), []),
    "driver": ("vbs_drivers.nodes.driver_node", "vbs_drivers.nodes.driver_params",
               ("limits.valve_settle_s", "99.0"), ("baud", "fast"), []),
    "depth_controller": ("vbs_control.nodes.depth_controller_node",
                         "vbs_control.nodes.depth_controller_params",
                         ("hold.band_m", "50.0"), ("reference.substeps", "2.5"), []),
    "recorder": ("vbs_bringup.nodes.recorder_node", "vbs_bringup.nodes.recorder_params",
                 ("queue_depth", "0"), ("include_hidden", "3"), ["-p", "output:=/tmp/x"]),
    "mission": ("vbs_bringup.nodes.mission_node", "vbs_bringup.nodes.mission_params",
                ("server_timeout_s", "-1.0"), ("server_timeout_s", "soon"), []),
    "replay": ("vbs_bringup.nodes.replay_node", "vbs_bringup.nodes.replay_params",
               ("rate", "-2.0"), ("loop", "sometimes"), ["-p", "bag:=/nonexistent"]),
    "foxglove": ("vbs_bringup.nodes.foxglove_node", "vbs_bringup.nodes.foxglove_params",
                 ("port", "70000"), ("include_hidden", "3"), []),
}
TABLES = {name: importlib.import_module(entry[1]) for name, entry in NODES.items()}


def _assert_one_line_refusal(proc, key: str, value: str) -> None:
    assert proc.proc.wait(timeout=60) == 2, proc.output()
    out = proc.output()
    lines = [line for line in out.splitlines() if line.strip()]
    assert "Traceback" not in out, out
    assert len(lines) == 1, f"expected one line, got:\n{out}"
    assert "configuration error" in lines[0] and key in lines[0] and value in lines[0], out


@pytest.mark.parametrize("node", sorted(NODES))
@pytest.mark.parametrize("which", ["out_of_range", "wrong_type"])
def test_a_bad_value_stops_the_node_in_one_line(start_python, node, which):
    module, _, bad_range, bad_type, extra = NODES[node]
    key, value = bad_range if which == "out_of_range" else bad_type
    proc = start_python("-m", module, "--ros-args", *extra, "-p", f"{key}:={value}",
                        name=f"{node}-{which}")
    _assert_one_line_refusal(proc, key, value)


def test_integers_for_float_parameters_start_the_plant(start_python):
    """``-p initial_depth_m:=3`` and ``-p initial_water_mass_kg:=-1`` (integers) for float
    parameters: converted, not an rclpy InvalidParameterTypeException."""
    proc = start_python("-m", "vbs_sim.nodes.plant_node", "--ros-args", "-r", "__ns:=/intp",
                        "-p", "initial_depth_m:=3", "-p", "initial_water_mass_kg:=-1",
                        "-p", "telemetry_rate_hz:=20", name="plant-ints")
    assert proc.wait_for_output("plant ready", 40), proc.output()
    assert "20 Hz frames" in proc.output() and "Traceback" not in proc.output()


def test_declare_parameters_converts_integers_and_refuses_in_one_line():
    """In-process with real rclpy: overrides -1 and 3 for double parameters come back as
    -1.0 and 3.0 (floats); an out-of-range double (refused by rclpy's own range check
    first) and a string are ParameterErrors of one line naming key, value, unit and range."""
    import rclpy
    from rclpy.parameter import Parameter
    from vbs_sim.nodes.common import declare_parameters

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        specs = (ParamSpec("a", 0.0, "m", -5.0, 5.0), ParamSpec("b", 0.0, "s", 0.0, 10.0),
                 ParamSpec("n", 4, "-", 1, 64))
        node = rclpy.create_node("conv", context=ctx, parameter_overrides=[
            Parameter("a", value=-1), Parameter("b", value=3), Parameter("n", value=16.0)])
        values = declare_parameters(node, specs)
        assert values == {"a": -1.0, "b": 3.0, "n": 16}
        assert type(values["a"]) is float and type(values["b"]) is float
        assert type(values["n"]) is int
        assert node.describe_parameter("a").read_only
        node.destroy_node()
        for override, expected in ((20.5, "a = 20.5 [m] is out of range; allowed [-5.0, 5.0]"),
                                   ("far", "a = 'far': expected a number [m], allowed "
                                           "[-5.0, 5.0]")):
            node = rclpy.create_node("bad", context=ctx, parameter_overrides=[
                Parameter("a", value=override)])
            with pytest.raises(ParameterError) as err:
                declare_parameters(node, specs)
            assert str(err.value) == expected
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("node", sorted(NODES))
def test_every_default_passes_its_own_check(node):
    table = TABLES[node]
    required = {s.name: "/tmp/x" for s in table.PARAMETERS if s.required}   # output, bag
    values = validate(table.PARAMETERS, required, table.CHECKS)
    assert set(values) == {s.name for s in table.PARAMETERS}
    names = [s.name for s in table.PARAMETERS]
    assert len(names) == len(set(names)), "a parameter is declared twice"
    assert all(s.kind for s in table.PARAMETERS), "every parameter has a kind to check"


def test_param_spec_converts_or_refuses_naming_value_unit_and_range():
    spec = ParamSpec("x", 1.0, "m", 0.0, 2.0)
    assert spec.check(1) == 1.0 and type(spec.check(1)) is float
    assert ParamSpec("v", [1.0], "V", 0.0, 24.0).check([9, 12]) == [9.0, 12.0]
    for value, message in ((3, "x = 3 [m] is out of range; allowed [0.0, 2.0]"),
                           (True, "x = True: expected a number [m], allowed [0.0, 2.0]"),
                           (float("nan"), "x = nan [m] is not finite; allowed [0.0, 2.0]")):
        with pytest.raises(ParameterError) as err:
            spec.check(value)
        assert str(err.value) == message
    with pytest.raises(ParameterError, match=r"mode = 'x': allowed one of a, b"):
        ParamSpec("mode", "a", choices=("a", "b")).check("x")
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) y; known: x"):
        validate((spec,), {"y": 1.0})


def test_specs_of_flattens_nested_dataclasses_with_dotted_names():
    from vbs_control.config import ControllerConfig

    names = [s.name for s in specs_of(ControllerConfig)]
    assert "period_s" in names and "reference.rate_fraction" in names
    assert "hold.band_m" in names
    band = next(s for s in specs_of(ControllerConfig) if s.name == "hold.band_m")
    assert (band.unit, band.lo, band.hi, band.default) == ("m", 1e-3, 10.0, 0.1)
