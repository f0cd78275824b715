"""The depth_controller node's parameters: one table, no ROS. The node's own (profile,
strategy, state file, diagnostics), the loop's (``depth_loop.LoopConfig``: goal defaults,
energy mode, recovery delay, leak warning), then every tuning parameter from the field
metadata of the dataclasses that use it (``vbs_sim.parameters.specs_of``): the shared
``ControllerConfig`` with its ``reference.*`` and ``hold.*`` sections, each strategy's
``Params`` (``<strategy>.*``) and the ``EstimatorConfig`` (``estimator.*``). Ranges are
stated once, next to the fields; the launcher checks a graph's values against this table,
and the README's table is generated from it. Gains are not parameters: they follow from the
model.
"""
from __future__ import annotations

from vbs_sim.parameters import ParamSpec, specs_of
from vbs_sim.profile import DEFAULT_PROFILE

from vbs_control.config import ControllerConfig
from vbs_control.controllers import DEFAULT_CONTROLLER, STRATEGIES
from vbs_control.depth_loop import ESTIMATOR_PREFIX
from vbs_control.estimator import EstimatorConfig
from vbs_control.loop_config import LOOP_SPECS

NODE: tuple[ParamSpec, ...] = (
    ParamSpec("profile", DEFAULT_PROFILE, doc="vbs_sim vehicle profile name or YAML path"),
    ParamSpec("strategy", DEFAULT_CONTROLLER, choices=tuple(STRATEGIES),
              doc="controller strategy (vbs_control.controllers.STRATEGIES)"),
    ParamSpec("state_file", "", doc="respawn state (JSON, vbs_control.loop_state); the "
                                    "launcher passes one in the run folder; '' = none"),
    ParamSpec("diagnostics_period_s", 1.0, "s", 0.1, 60.0, doc="between /diagnostics messages"),
) + LOOP_SPECS
CONTROL: tuple[ParamSpec, ...] = specs_of(ControllerConfig) + tuple(
    spec for name, cls in STRATEGIES.items() for spec in specs_of(cls.Params, f"{name}."))
ESTIMATOR: tuple[ParamSpec, ...] = specs_of(EstimatorConfig, ESTIMATOR_PREFIX)

PARAMETERS: tuple[ParamSpec, ...] = NODE + CONTROL + ESTIMATOR
CHECKS = ()
