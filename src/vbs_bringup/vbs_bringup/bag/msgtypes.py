"""Resolve a ROS 2 type string (``vbs_interfaces/msg/TankState``) to its generated Python
class by importlib. The generated modules need no rclpy; the recorder and replay nodes use
this to create typed (raw) subscriptions and publishers."""
from __future__ import annotations

import importlib
import re
from functools import lru_cache

from .schema import SchemaError, split_type_name


def _snake_case(name: str) -> str:
    """rosidl's module name of a type: ``GoToDepth`` -> ``go_to_depth``."""
    return re.sub(r"(?<=[a-z0-9])([A-Z])|(?<=[A-Z])([A-Z])(?=[a-z])", r"_\1\2", name).lower()


@lru_cache(maxsize=256)
def message_class(type_name: str) -> type:
    """``pkg/msg/Type`` (or ``pkg/Type``, ``pkg/action/X_FeedbackMessage``) -> the class."""
    pkg, kind, name = split_type_name(type_name)
    module_name = f"{pkg}.{kind}"
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise SchemaError(f"cannot import {module_name} for type {type_name!r}: {exc} "
                          "(is the interface package built into this environment?)") from None
    if hasattr(module, name):
        return getattr(module, name)
    # generated parts of an action/service (X_FeedbackMessage) live in the parent's module
    parent = name.split("_", 1)[0]
    try:
        private = importlib.import_module(f"{module_name}._{_snake_case(parent)}")
        return getattr(private, name)
    except (ImportError, AttributeError):
        raise SchemaError(f"module {module_name} has no type {name!r} "
                          f"(for {type_name!r})") from None
