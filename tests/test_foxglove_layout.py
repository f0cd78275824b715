"""docs/foxglove_layout.json (issue 12): a layout in the form the Foxglove app exports and
imports (``configById`` + the panel ``layout`` tree), whose every message path names a graph
topic and a field its type has, with the panels the issue asks for. No app here: what it would
show is checked against the generated message types."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from test_graph_e2e import GRAPH_TOPICS
from vbs_bringup.bag.msgtypes import message_class
from vbs_bringup.nodes import foxglove_params

from vbs_sim import topics

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove_layout.json"
NS = topics.DEFAULT_NAMESPACE
TYPES = {**GRAPH_TOPICS, f"{NS}/{topics.DEPTH_SETPOINT}": "std_msgs/msg/Float64"}
PANEL_TYPES = {"Plot", "StateTransitions", "DiagnosticSummary", "Publish", "CallService"}
MODIFIERS = {"abs", "negative", "sqrt", "round", "sign", "log10", "deg2rad", "rad2deg"}
PLOTTABLE = {"double", "float", "boolean", "int8", "uint8", "int16", "uint16", "int32",
             "uint32", "int64", "uint64", "string"}
# what the issue asks the layout to show: panel title -> a path it must plot
REQUIRED = {
    "Depth and setpoint": f"{NS}/controller/status.setpoint_depth_m",
    "Heave velocity": f"{NS}/plant/state.heave_velocity_mps",
    "Ballast and net buoyancy": f"{NS}/plant/state.net_buoyancy_kg",
    "Pump power": f"{NS}/actuators/state.pump_power_w",
    "Pump energy": f"{NS}/actuators/state.pump_energy_j",
    "Tank vs sea pressure": f"{NS}/plant/tank.air_pressure_pa",
    "Valves, pump and phase": f"{NS}/actuators/state.fill_valve_open",
}


@pytest.fixture(scope="module")
def layout() -> dict:
    return json.loads(LAYOUT.read_text())


def _leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _field_type(type_name: str, fields: list[str]) -> str:
    """The rosidl type string of ``type_name``'s nested field ``fields`` (KeyError if none)."""
    for i, name in enumerate(fields):
        kind = message_class(type_name).get_fields_and_field_types()[name]
        if i == len(fields) - 1:
            return kind
        type_name = kind
    raise KeyError(fields)


def _paths(config: dict) -> list[str]:
    return [p["value"] for p in config.get("paths", [])]


def test_every_panel_is_placed_and_of_a_known_type(layout):
    placed = _leaves(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"]), "panels placed == panels configured"
    for panel_id in placed:
        assert panel_id.split("!")[0] in PANEL_TYPES, panel_id


def test_every_message_path_names_a_graph_topic_and_a_plottable_field(layout):
    bad = []
    for panel_id, config in layout["configById"].items():
        for path in _paths(config):
            match = re.fullmatch(r"(/[\w/]+?)\.([\w.]+?)(?:\.@(\w+))?", path)
            if not match:
                bad.append(f"{panel_id}: {path} is not topic.field[.@modifier]")
                continue
            topic, fields, modifier = match.groups()
            if topic not in TYPES:
                bad.append(f"{panel_id}: {topic} is not a graph topic")
                continue
            try:
                kind = _field_type(TYPES[topic], fields.split("."))
            except KeyError:
                bad.append(f"{panel_id}: {TYPES[topic]} has no field {fields}")
                continue
            if kind not in PLOTTABLE or (modifier and modifier not in MODIFIERS):
                bad.append(f"{panel_id}: {path} is a {kind} (modifier {modifier})")
    assert not bad, "\n".join(bad)


def test_the_panels_the_issue_asks_for(layout):
    by_title = {c.get("foxglovePanelTitle"): c for c in layout["configById"].values()}
    for title, path in REQUIRED.items():
        assert title in by_title, f"no panel {title!r}; have {sorted(by_title)}"
        assert path in _paths(by_title[title]), (title, path)
    diagnostics = [c for k, c in layout["configById"].items() if k.startswith("DiagnosticSummary")]
    assert [c["topicToRender"] for c in diagnostics] == [topics.DIAGNOSTICS]


def test_publish_and_service_panels_match_what_the_foxglove_node_offers(layout):
    defaults = {s.name: s.default for s in foxglove_params.PARAMETERS}
    publish = [c for k, c in layout["configById"].items() if k.startswith("Publish")]
    for config in publish:
        relative = config["topicName"].removeprefix(NS + "/")
        assert relative in defaults["client_publish_topics"], config["topicName"]
        assert config["datatype"] == TYPES[config["topicName"]]
        json.loads(config["value"])
    services = [c for k, c in layout["configById"].items() if k.startswith("CallService")]
    assert {c["serviceName"].removeprefix(NS + "/") for c in services} == set(
        defaults["services"])
    for config in services:
        json.loads(config["requestPayload"])
