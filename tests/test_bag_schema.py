"""Schema text and type hashes exactly as rosbag2 stores them (vbs_bringup.bag.schema)."""
import sys
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from vbs_bringup.bag.schema import (
    SEPARATOR,
    SchemaError,
    message_definition,
    normalize_type_name,
    type_hash,
)

SHARE = Path(sys.prefix) / "share"


def _msg(pkg: str, name: str) -> str:
    return (SHARE / pkg / "msg" / f"{name}.msg").read_text()


def test_fluid_pressure_schema_is_rosbag2_concatenation_of_msg_files():
    # rosbag2's LocalMessageDefinitionSource: root text, then for each dependency "\n",
    # 80 '=' , "MSG: <name as written in the field>", its text; depth-first, each once.
    expected = (_msg("sensor_msgs", "FluidPressure")
                + "\n" + SEPARATOR + "\nMSG: std_msgs/Header\n" + _msg("std_msgs", "Header")
                + "\n" + SEPARATOR + "\nMSG: builtin_interfaces/Time\n"
                + _msg("builtin_interfaces", "Time"))
    definition = message_definition("sensor_msgs/msg/FluidPressure")
    assert definition.encoding == "ros2msg"
    assert definition.text == expected


def test_dependencies_are_visited_depth_first_in_sorted_order_once_each():
    text = message_definition("geometry_msgs/msg/PoseWithCovarianceStamped").text
    headers = [line for line in text.splitlines() if line.startswith("MSG: ")]
    # the root's deps {geometry_msgs/PoseWithCovariance, std_msgs/Header} sorted, each
    # followed by its own deps before the next sibling
    assert headers == ["MSG: geometry_msgs/PoseWithCovariance", "MSG: geometry_msgs/Pose",
                       "MSG: geometry_msgs/Point", "MSG: geometry_msgs/Quaternion",
                       "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]


def test_relative_field_types_resolve_in_the_package():
    text = message_definition("diagnostic_msgs/msg/DiagnosticArray").text
    headers = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert headers == ["MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue",
                       "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]


@pytest.mark.parametrize("type_name", [
    "vbs_interfaces/msg/TankState", "vbs_interfaces/msg/VehicleState",
    "vbs_interfaces/msg/UnoTelemetry", "vbs_interfaces/msg/BallastCommand",
    "vbs_interfaces/msg/ControllerStatus", "vbs_interfaces/msg/PumpCommand",
    "vbs_interfaces/msg/ValveCommand", "sensor_msgs/msg/FluidPressure",
    "geometry_msgs/msg/PoseWithCovarianceStamped", "diagnostic_msgs/msg/DiagnosticArray",
    "rosgraph_msgs/msg/Clock", "std_msgs/msg/Float64", "action_msgs/msg/GoalStatusArray",
    "vbs_interfaces/action/GoToDepth_FeedbackMessage",
])
def test_schema_text_hashes_to_the_installed_rihs01(type_name):
    # An independent check of the whole text: rosbags parses it and computes the RIHS01 hash
    # from the parsed fields, which must equal the hash rosidl generated from the sources.
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(type_name).text, type_name))
    rihs01 = type_hash(type_name)
    assert rihs01.startswith("RIHS01_") and len(rihs01) == len("RIHS01_") + 64
    assert store.hash_rihs01(type_name) == rihs01


def test_short_type_names_are_normalized():
    assert normalize_type_name("std_msgs/Header") == "std_msgs/msg/Header"
    assert message_definition("std_msgs/Float64").type_name == "std_msgs/msg/Float64"


def test_unknown_type_raises_schema_error_naming_it():
    with pytest.raises(SchemaError, match="no_such_pkg/msg/Nope"):
        message_definition("no_such_pkg/msg/Nope")
    with pytest.raises(SchemaError, match="not of the form"):
        message_definition("not a type")
    with pytest.raises(SchemaError, match="no RIHS01 hash"):
        type_hash("std_msgs/msg/NoSuchType")
