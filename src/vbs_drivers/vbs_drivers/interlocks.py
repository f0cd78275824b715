"""Interlocks of the ballast hydraulics: which pump directions the present state forbids.

Each interlock has a name (reported as ``limited_by`` and on /diagnostics) and blocks the fill
(+1) and/or drain (-1) direction. ``no_return`` blocks filling when the reading's
``fill_allowance_kg`` (what the recovery envelope still allows, vbs_drivers.recovery) is used
up; ``pump_unproven`` when its ``proof_allowance_kg`` (the water the drain path's proof still
allows in, vbs_drivers.pump_proof) is. They are evaluated from the driver's own estimates (tank
water mass from the flow sensor, sea pressure from the transducer), never from ground truth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vbs_drivers.limits import DriverLimits

TANK_FULL = "tank_full"                      # estimated water mass at the full limit
TANK_EMPTY = "tank_empty"                    # estimated water mass at the empty limit
RATED_DEPTH = "rated_depth"                  # at/below the rated depth: no filling
PUMP_PRESSURE_LIMIT = "pump_pressure_limit"  # head the pump would work against > its rating
ESTIMATE_INVALID = "estimate_invalid"        # NaN water mass or pressure: pump stays off
NO_RETURN = "no_return"                      # more water would put the vehicle past recovery
PUMP_UNPROVEN = "pump_unproven"              # past the neutral water without a drain proof

# A fill allowed for a frame runs the whole frame: the fill valve lets ~7 g in per 0.1 s at
# 30 m (more deeper), so the proof's ceiling blocks fills this far below it (else a fill
# started just under neutral ends past it, unproven)
PROOF_FRAME_FILL_KG = 0.012

# Order = priority when several limit one command (the most safety-relevant first).
PRIORITY = (ESTIMATE_INVALID, PUMP_PRESSURE_LIMIT, RATED_DEPTH, NO_RETURN, PUMP_UNPROVEN,
            TANK_FULL, TANK_EMPTY)


@dataclass(frozen=True)
class TankReading:
    """The driver's estimate of the hydraulic state (SI, absolute pressures)."""

    water_mass_kg: float          # [kg] water in the tank (flow-sensor estimate)
    sea_pressure_pa: float        # [Pa] absolute ambient pressure at the vehicle
    tank_air_pressure_pa: float   # [Pa] absolute pressure of the tank's air cushion
    fill_allowance_kg: float = math.inf  # [kg] water the no-return interlock still allows
                                         # in (vbs_drivers.recovery); inf: no such limit
    proof_allowance_kg: float = math.inf  # [kg] water the drain path's proof still allows
                                          # in (vbs_drivers.pump_proof); inf: no such limit


def pump_head_pa(direction: int, reading: TankReading) -> float:
    """Pressure rise the pump must produce [Pa]: outlet minus inlet pressure.

    Fill (+1) pumps sea -> tank (outlet = tank air), drain (-1) pumps tank -> sea. Negative
    means the pressure difference helps the flow.
    """
    if direction == 1:
        return reading.tank_air_pressure_pa - reading.sea_pressure_pa
    if direction == -1:
        return reading.sea_pressure_pa - reading.tank_air_pressure_pa
    return 0.0


def blocked_directions(limits: DriverLimits, reading: TankReading) -> dict[str, set[int]]:
    """Active interlocks -> the pump directions each one forbids."""
    active: dict[str, set[int]] = {}
    values = (reading.water_mass_kg, reading.sea_pressure_pa, reading.tank_air_pressure_pa)
    if not all(math.isfinite(v) for v in values):
        active[ESTIMATE_INVALID] = {1, -1}
        return active
    if reading.water_mass_kg >= limits.tank_full_water_mass_kg:
        active[TANK_FULL] = {1}
    if reading.water_mass_kg <= limits.tank_empty_water_mass_kg:
        active[TANK_EMPTY] = {-1}
    if limits.depth_from_sea_pressure_m(reading.sea_pressure_pa) >= limits.rated_depth_m:
        active[RATED_DEPTH] = {1}
    if not reading.fill_allowance_kg > 0.0:
        active[NO_RETURN] = {1}
    if not reading.proof_allowance_kg > PROOF_FRAME_FILL_KG:
        active[PUMP_UNPROVEN] = {1}
    over = {d for d in (1, -1) if pump_head_pa(d, reading) > limits.pump_max_pressure_pa}
    if over:
        active[PUMP_PRESSURE_LIMIT] = over
    return active


def first_blocking(active: dict[str, set[int]], direction: int) -> str:
    """Name of the highest-priority interlock forbidding ``direction`` ('' if none)."""
    for name in PRIORITY:
        if direction in active.get(name, ()):
            return name
    return ""
