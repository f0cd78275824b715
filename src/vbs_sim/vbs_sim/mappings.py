"""Nested mappings: the one deep merge (profile ``extends``, the launcher's parameter files)."""
from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any


def deep_merge(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``top`` laid over it: a key of ``top`` replaces the key of ``base``,
    except that two mappings under the same key are merged (recursively). Neither input is
    modified and the result shares no nested object with them (deep copies)."""
    out = copy.deepcopy(dict(base))
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out
