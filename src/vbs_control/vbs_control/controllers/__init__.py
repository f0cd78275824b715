"""Depth-control strategies behind one interface (``base.DepthController``): the registry.

Each strategy is a sibling module here implementing the base's ``_feedback``, with its own
parameters as a ``Params`` dataclass of ``vbs_sim.parameters.param()`` fields; add one by
writing it and listing it in ``STRATEGIES`` (the depth_controller node then declares its
``<name>.*`` parameters). ``make_controller(name, profile)`` builds one; every default comes
from the dataclasses' fields (``vbs_control.config``).
"""
from __future__ import annotations

from typing import Any

from vbs_sim.parameters import ParameterError
from vbs_sim.profile import VehicleProfile

from ..config import build_config
from ..model import VehicleModel
from .base import DepthController
from .cascaded_pid import CascadedPID
from .sliding_mode import SlidingMode

STRATEGIES: dict[str, type[DepthController]] = {
    CascadedPID.name: CascadedPID,
    SlidingMode.name: SlidingMode,
}
DEFAULT_CONTROLLER = CascadedPID.name


def make_controller(name: str, profile: VehicleProfile | None = None, *,
                    model: VehicleModel | None = None, **overrides) -> DepthController:
    """A controller by name ("cascaded_pid" or "sliding_mode") for a vbs_sim profile.

    Parameters: the dataclasses' defaults, then the profile's ``controller`` section, then
    ``overrides``; flat names as the node has them (``period_s``, ``reference.*``,
    ``hold.*``, ``<strategy>.*``; the parameters of the other strategies are ignored).
    ``model`` replaces the profile's model (e.g. a deliberately wrong one).
    """
    if name not in STRATEGIES:
        raise ParameterError(f"strategy = {name!r}: allowed one of {', '.join(STRATEGIES)}")
    if model is None:
        if profile is None:
            raise ValueError("make_controller: give a profile or a model")
        model = VehicleModel.from_profile(profile)
    values: dict[str, Any] = {}
    if profile is not None:
        try:
            values.update(dict(profile["controller"] or {}))
        except (KeyError, TypeError):
            pass
    values.update(overrides)
    own: dict[str, Any] = {}
    for key in list(values):
        head, dot, rest = key.partition(".")
        if dot and head in STRATEGIES:
            value = values.pop(key)
            if head == name:
                own[rest] = value
    cls = STRATEGIES[name]
    config, params = build_config(cls.Params, {**values, **own})
    return cls(model, config, params)
