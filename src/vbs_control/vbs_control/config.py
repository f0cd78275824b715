"""The controller's configuration: the shared ``ControllerConfig`` and how flat parameters
become it.

Every parameter is a ``vbs_sim.parameters.param()`` field (default, unit, range, meaning,
stated once): ``ControllerConfig`` here (with the ``reference.*`` section of
``reference.ReferenceConfig`` and the ``hold.*`` section of ``hold.HoldConfig``), each
strategy's ``Params`` (``<strategy>.*``) and the estimator's ``EstimatorConfig``
(``estimator.*``). The depth_controller node declares exactly these
(``vbs_control.nodes.depth_controller_params``); ``build_config`` turns such a flat set
into the config and the strategy's own parameters.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from vbs_sim.parameters import check_fields, from_flat, param, specs_of, validate

from .hold import HoldConfig
from .reference import ReferenceConfig


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters shared by all strategies (units in the names)."""

    period_s: float = param(0.1, "s", 0.01, 2.0, doc="nominal control period (first step)")
    linear_distance_m: float = param(1.0, "m", 0.05, 20.0,
                                     doc="depth error that saturates the pump: sets the "
                                         "bandwidth")
    min_depth_m: float = param(0.0, "m", 0.0, 100.0, doc="shallowest setpoint")
    floor_depth_m: float = param(0.0, "m", 0.0, 12000.0,
                                 doc="sea floor; 0 = none (profile sea.floor_depth_m also used)")
    floor_margin_m: float = param(2.0, "m", 0.0, 100.0,
                                  doc="deepest setpoint this far above the floor")
    on_fraction: float = param(0.6, "-", 0.0, 1.0,
                               doc="pump on above this fraction of the 9 V flow")
    off_fraction: float = param(0.3, "-", 0.0, 1.0,
                                doc="pump off below this fraction (hysteresis)")
    min_dwell_s: float = param(1.0, "s", 0.0, 60.0,
                               doc="minimum pump-off time before a small (< 9 V flow) pulse")
    resync_error_m: float = param(3.0, "m", 0.5, 100.0,
                                  doc="reference re-synced to the estimate beyond this error")
    hold_band_m: float = param(0.5, "m", 0.01, 10.0,
                               doc='phase "hold" when the reference is this close to the '
                                   "setpoint")
    tank_margin_kg: float = param(0.05, "kg", 0.0, 1.0,
                                  doc="stay this far from the tank empty/full limits")
    fill_margin_counts: float = param(0.0, "-", 0.0, 5.0,
                                      doc="no fill request within this many depth ADC counts "
                                          "of the rated depth")
    rated_margin_m: float = param(0.5, "m", 0.0, 20.0,
                                  doc="deepest setpoint this far above the rated depth (room "
                                      "for the hold's excursion)")
    economy_speed_mps: float = param(0.2, "m/s", 0.05, 2.0,
                                     doc="cruise speed of the economy energy mode (slower is "
                                         "within the speed estimate's noise: no coast)")
    start_max_sd_kg: float = param(0.05, "kg", 1e-3, 10.0,
                                   doc="submerged at rest, a transit starts once the dB "
                                       "estimate's standard deviation is below this (a "
                                       "fresh filter at depth starts from a 0.5 kg prior)")
    start_max_wait_s: float = param(20.0, "s", 0.0, 600.0,
                                    doc="... or after this long, whatever the estimate")
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    hold: HoldConfig = field(default_factory=HoldConfig)

    def __post_init__(self):
        check_fields(self)


def build_config(strategy_params: type, values: Mapping[str, Any]
                 ) -> tuple[ControllerConfig, Any]:
    """Flat parameters (``reference.x`` / ``hold.x`` dotted, the strategy's own
    unprefixed) -> the shared ControllerConfig and an instance of ``strategy_params`` (the
    strategy's ``Params`` dataclass). Unknown names are refused with the known ones."""
    shared, own = specs_of(ControllerConfig), specs_of(strategy_params)
    names = {s.name for s in shared}
    checked = validate(shared + own, values)
    config = from_flat(ControllerConfig, {k: v for k, v in checked.items() if k in names})
    return config, from_flat(strategy_params, {k: v for k, v in checked.items()
                                               if k not in names})
