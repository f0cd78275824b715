"""Depth-control strategies behind one interface (``base.DepthController``): the registry.

Each strategy is a sibling module here implementing the base's ``_feedback``; add one by
writing it and listing it in ``STRATEGIES``. ``make_controller(name, profile)`` builds one
with the parameters of ``vbs_control/config/controller.yaml`` (``vbs_control.config``).
"""
from __future__ import annotations

from typing import Any

from vbs_sim.profile import VehicleProfile

from ..config import build_config, load_controller_config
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
                    model: VehicleModel | None = None, config_path: str | None = None,
                    **overrides) -> DepthController:
    """A controller by name ("cascaded_pid" or "sliding_mode") for a vbs_sim profile.

    Parameters: controller.yaml's common section, then its section for ``name``, then the
    profile's ``controller`` section, then ``overrides`` (flat names; ``reference.*``,
    ``hold.*``).
    ``model`` replaces the profile's model (e.g. a deliberately wrong one).
    """
    if name not in STRATEGIES:
        raise ValueError(f"make_controller: unknown controller {name!r}; "
                         f"known: {sorted(STRATEGIES)}")
    if model is None:
        if profile is None:
            raise ValueError("make_controller: give a profile or a model")
        model = VehicleModel.from_profile(profile)
    params = load_controller_config(config_path)
    values: dict[str, Any] = {}
    for key, value in params.items():
        head = key.split(".", 1)[0]
        if head in STRATEGIES:
            if head == name:
                values[key.split(".", 1)[1]] = value
        else:
            values[key] = value
    if profile is not None:
        try:
            values.update(dict(profile["controller"] or {}))
        except (KeyError, TypeError):
            pass
    values.update(overrides)
    values.pop("controller", None)
    values.pop("strategy", None)
    cfg, strategy_params = build_config(values)
    return STRATEGIES[name](model, cfg, **strategy_params)
