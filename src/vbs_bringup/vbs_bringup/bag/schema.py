"""Message definitions and type hashes of ROS 2 types, as rosbag2 stores them in a bag.

rosbag2 (``rosbag2_cpp/message_definitions/local_message_definition_source.cpp``) writes the
schema of a channel as the type's own ``.msg`` text followed, for each dependency in
depth-first order (each type once, the dependencies of one type visited in sorted order), by a
line of 80 ``=``, a line ``MSG: <type as written in the field>`` and that type's ``.msg``
text. Where no ``.msg`` exists it falls back to the ``.idl`` files (encoding ``ros2idl``).
This module reproduces that text from the interface files installed under
``<prefix>/share/<pkg>/{msg,srv,action}/`` and reads the RIHS01 type hash from the
``<Type>.json`` type description that rosidl installs next to them. No rclpy here.

Action topics (``<action>/_action/feedback``) carry generated types (``pkg/action/X_Feedback``,
``X_FeedbackMessage`` ...) that have no file of their own; their text is derived from the
``.action`` file the way rosidl derives the types, so that readers can decode them. A
service's request and response (``pkg/srv/X_Request``, ``X_Response``: the Foxglove node
advertises services with them) are the two sections of its ``.srv`` file likewise.
"""
from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80
ENCODING_MSG = "ros2msg"
ENCODING_IDL = "ros2idl"

# Same patterns as rosbag2's LocalMessageDefinitionSource (field types of .msg, includes of .idl)
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8",
    "int16", "uint16", "int32", "uint32", "int64", "uint64", "string"})
_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")
_ACTION_SUFFIXES = ("_Goal", "_Result", "_Feedback", "_FeedbackMessage")
_SERVICE_SUFFIXES = ("_Request", "_Response")
_MAX_DEPTH = 50  # rosbag2's ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH


class SchemaError(LookupError):
    """A type's definition or hash could not be found or understood."""


@dataclass(frozen=True)
class MessageDefinition:
    """The schema of a channel: encoding (``ros2msg``/``ros2idl``) and the full text."""

    type_name: str   # normalized, e.g. "sensor_msgs/msg/FluidPressure"
    encoding: str
    text: str


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``pkg/Type`` or ``pkg/msg/Type`` -> (pkg, interface kind, Type)."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise SchemaError(f"type name {type_name!r} is not of the form 'pkg/Type' or "
                          "'pkg/msg/Type'")
    pkg, kind, name = match.groups()
    return pkg, kind or "msg", name


def normalize_type_name(type_name: str) -> str:
    """``std_msgs/Header`` -> ``std_msgs/msg/Header`` (the form rosbag2 uses for channels)."""
    return "/".join(split_type_name(type_name))


def share_dirs() -> list[Path]:
    """The install prefixes' ``share`` folders: AMENT_PREFIX_PATH entries, then this venv."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / "share"
        if share not in seen and share.is_dir():
            seen.append(share)
    return seen


def _find_file(pkg: str, kind: str, name: str, suffix: str) -> Path | None:
    for share in share_dirs():
        path = share / pkg / kind / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def _action_part_text(pkg: str, name: str) -> str | None:
    """Text of a generated action sub-type (``X_Goal``...), derived from ``X.action``."""
    for suffix in _ACTION_SUFFIXES:
        if name.endswith(suffix):
            action = name[: -len(suffix)]
            break
    else:
        return None
    path = _find_file(pkg, "action", action, ".action")
    if path is None:
        return None
    if suffix == "_FeedbackMessage":  # rosidl: goal id, then the feedback
        return (f"unique_identifier_msgs/UUID goal_id\n"
                f"{pkg}/action/{action}_Feedback feedback\n")
    sections = re.split(r"^---[ \t]*$\n?", path.read_text(), flags=re.MULTILINE)
    if len(sections) != 3:
        raise SchemaError(f"{path}: expected 3 sections separated by '---', "
                          f"found {len(sections)}")
    index = {"_Goal": 0, "_Result": 1, "_Feedback": 2}[suffix]
    return sections[index]


def _service_part_text(pkg: str, name: str) -> str | None:
    """Text of a service's request or response (``X_Request``...), from ``X.srv``."""
    suffix = next((s for s in _SERVICE_SUFFIXES if name.endswith(s)), None)
    if suffix is None:
        return None
    path = _find_file(pkg, "srv", name[: -len(suffix)], ".srv")
    if path is None:
        return None
    sections = re.split(r"^---[ \t]*$\n?", path.read_text(), flags=re.MULTILINE)
    if len(sections) != 2:
        raise SchemaError(f"{path}: expected 2 sections separated by '---', "
                          f"found {len(sections)}")
    return sections[_SERVICE_SUFFIXES.index(suffix)]


@lru_cache(maxsize=512)
def _definition_file_text(pkg: str, kind: str, name: str, suffix: str) -> str | None:
    path = _find_file(pkg, kind, name, suffix)
    if path is not None:
        return path.read_text()
    if kind == "action" and suffix == ".msg":
        return _action_part_text(pkg, name)
    if kind == "srv" and suffix == ".msg":   # a service's request/response (Foxglove services)
        return _service_part_text(pkg, name)
    return None


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)  # rosbag2 keeps them in a std::set: byte-wise sorted


def _full_text(root: str, suffix: str) -> str:
    seen: set[str] = set()

    def load(type_name: str) -> tuple[str, str]:
        pkg, kind, name = split_type_name(type_name)
        text = _definition_file_text(pkg, kind, name, suffix)
        if text is None:
            raise FileNotFoundError(type_name)
        return text, pkg

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise SchemaError(f"reached the maximum recursion depth resolving {root!r}")
        text, pkg = load(type_name)
        deps = (_msg_dependencies(text, pkg) if suffix == ".msg"
                else sorted(set(_IDL_INCLUDE.findall(text))))
        result = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                result += "\n" + _delimiter(dep, suffix) + append(dep, depth - 1)
        return result

    if suffix == ".msg":
        return append(root, _MAX_DEPTH)
    return _delimiter(root, suffix) + append(root, _MAX_DEPTH)


def _delimiter(type_name: str, suffix: str) -> str:
    return f"{SEPARATOR}\n{'MSG' if suffix == '.msg' else 'IDL'}: {type_name}\n"


@lru_cache(maxsize=256)
def message_definition(type_name: str) -> MessageDefinition:
    """The full ``ros2msg`` schema text of a type, exactly as rosbag2 writes it.

    Falls back to ``ros2idl`` when a type (or one of its dependencies) has no ``.msg``.
    Raises SchemaError naming the type and the share folders searched.
    """
    normalized = normalize_type_name(type_name)
    try:
        return MessageDefinition(normalized, ENCODING_MSG, _full_text(normalized, ".msg"))
    except FileNotFoundError:
        pass
    try:
        return MessageDefinition(normalized, ENCODING_IDL, _full_text(normalized, ".idl"))
    except FileNotFoundError as exc:
        searched = ", ".join(str(s) for s in share_dirs()) or "(none)"
        raise SchemaError(f"no .msg or .idl definition of {exc.args[0]!r} (needed by "
                          f"{normalized!r}) under the share folders {searched}") from None


@lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of a type, from the ``.json`` type description rosidl installs.

    Generated action/service sub-types are looked up in their parent's ``.json``.
    """
    normalized = normalize_type_name(type_name)
    pkg, kind, name = split_type_name(normalized)
    candidates = [name]
    for suffix in _ACTION_SUFFIXES + ("_Request", "_Response", "_Event"):
        if name.endswith(suffix):
            candidates.append(name[: -len(suffix)])
    for candidate in candidates:
        path = _find_file(pkg, kind, candidate, ".json")
        if path is None:
            continue
        for entry in json.loads(path.read_text()).get("type_hashes", []):
            if entry.get("type_name") == normalized:
                return entry["hash_string"]
    raise SchemaError(f"no RIHS01 hash of {normalized!r} in "
                      f"share/{pkg}/{kind}/{{{','.join(candidates)}}}.json")
