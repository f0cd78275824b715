"""The depth controller loop's own parameters (the node's, unprefixed; depth_loop.DepthLoop)."""
from __future__ import annotations

from dataclasses import dataclass

from vbs_sim.parameters import check_fields, param, specs_of


@dataclass(frozen=True)
class LoopConfig:
    """The loop's own parameters (the node's, unprefixed)."""

    default_tolerance_m: float = param(0.5, "m", 0.01, 10.0,
                                       doc="arrival band of a goal that gives none")
    default_timeout_s: float = param(900.0, "s", 1.0, 1e6,
                                     doc="timeout of a goal that gives none")
    energy_mode: str = param("fast", "-", choices=("fast", "economy"),
                             doc="energy mode of goals that give none (economy: slower, "
                                 "less pump energy)")
    recovery_delay_s: float = param(2.0, "s", 0.0, 60.0,
                                    doc="emergency drain starts this late (the Uno watchdog) "
                                        "in the no-return cap")
    max_stop_distance_m: float = param(0.0, "m", 0.0, 1000.0,
                                       doc="stopping-distance envelope: the planned net "
                                           "buoyancy is capped so that a full-rate brake "
                                           "started recovery_delay_s late (a cancel) stops "
                                           "within this of the present depth, descending "
                                           "and ascending; 0 = off")
    leak_warn_kg: float = param(0.15, "kg", 0.01, 5.0,
                                doc="leak WARN when the buoyancy bias grows heavier by this")
    leak_window_s: float = param(120.0, "s", 10.0, 3600.0,
                                 doc="... within this time")
    count_latency_s: float = param(0.0, "s", 0.0, 1.0,
                                   doc="the flow count shows the water this long before its "
                                       "stamp (its lag in a flow; HIL: 0.04); the estimate's "
                                       "water is compared with it then")
    hold_mass_steps: bool = param(True, "-",
                                  doc="the hold moves ballast by MODE_MASS_STEP pulses "
                                      "(gram level); false: rate commands")

    def __post_init__(self):
        check_fields(self)


LOOP_SPECS = specs_of(LoopConfig)
