"""Depth-control strategies behind one interface (vbs_control.controller)."""
from __future__ import annotations

from ..controller import ControlOutput, DepthController, make_controller
from .cascaded_pid import CascadedPID
from .sliding_mode import SlidingMode

STRATEGIES: dict[str, type[DepthController]] = {
    CascadedPID.name: CascadedPID,
    SlidingMode.name: SlidingMode,
}
DEFAULT_CONTROLLER = CascadedPID.name

__all__ = ["STRATEGIES", "DEFAULT_CONTROLLER", "ControlOutput", "DepthController",
           "make_controller", "CascadedPID", "SlidingMode"]
