"""The no-return interlock (issue 10): how much more water the driver may let into the tank
before an emergency drain could no longer stop the vehicle above its limit depth, and the
margin to the no-return depth, from ``vbs_sim.no_return.RecoveryEnvelope``. No ROS in here.

The driver knows its depth (the transducer), its tank water (the flow count) and, from the
depth over the last ``velocity_window_s``, its heave velocity. Its excess is
dB = m_w - m_w,neutral (the profile's neutral water; a buoyancy bias the driver cannot see
is the controller's to estimate). The envelope assumes the vehicle sinks at the terminal
velocity of that excess; a vehicle sinking faster (braking from a heavier state) is taken
at the excess whose terminal velocity it has (k w^2 / g, eq. 17 with dw/dt = 0), whichever
is larger (the velocity less 3 sigma of its estimate, so reading noise does not count).

- ``fill_allowance_kg`` = the largest excess whose drain, started ``delay_s`` from now (the
  firmware watchdog's 2 s by default: the slowest layer that would start it), stops at or
  above ``rated depth + stop_margin_m``, minus the present excess. The allocator's
  ``no_return`` interlock refuses fills when it is used up and clips mass steps to it.
  The layers nest: the controller plans to stop above the rated depth, the driver refuses
  what would stop deeper than the rated depth + the margin (1 m: the firmware's warning
  level), the firmware drains by itself past its critical level (62 m).
- ``margin_m`` = the no-return depth of the present excess minus the present depth (inf
  while light): published in ActuatorState.no_return_margin_m and on /diagnostics.

The envelope (0.2 s to build on an idle core) is built once per profile, calibration curve
and delay, and shared.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from vbs_sim.calibration import Calibration
from vbs_sim.no_return import DrainModel, RecoveryEnvelope
from vbs_sim.parameters import check_fields, param
from vbs_sim.profile import VehicleProfile

_ENVELOPES: dict[tuple, tuple[DrainModel, RecoveryEnvelope]] = {}


@dataclass(frozen=True, kw_only=True)
class NoReturnConfig:
    """The interlock's choices (the driver node's ``no_return.*`` parameters)."""

    delay_s: float = param(2.0, "s", 0.0, 60.0,
                           doc="delay before an emergency drain starts (firmware watchdog)")
    stop_margin_m: float = param(1.0, "m", 0.0, 1000.0,
                                 doc="fills refused when that drain would stop deeper than "
                                     "the rated depth + this")
    velocity_window_s: float = param(2.0, "s", 0.2, 60.0,
                                     doc="heave velocity from the depth over this window")

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class RecoveryState:
    fill_allowance_kg: float   # [kg] water still allowed in (<= 0: no fill)
    margin_m: float            # [m] no-return depth of the excess minus the depth (inf: light)
    stop_depth_m: float        # [m] where a drain started after the delay would stop
    excess_kg: float           # [kg] excess the look-ups used (heavy +)
    velocity_mps: float        # [m/s] heave velocity estimate, + down


def envelope_for(profile: VehicleProfile, calibration: Calibration | None, delay_s: float
                 ) -> tuple[DrainModel, RecoveryEnvelope]:
    curve = () if calibration is None else (tuple(calibration.pump_curve_voltage_v),
                                            tuple(calibration.pump_curve_flow_kgps),
                                            tuple(calibration.pump_curve_head_pa))
    key = (profile.name, id(profile) if profile.name == "" else 0, curve, delay_s)
    if key not in _ENVELOPES:
        model = DrainModel.from_profile(profile, calibration)
        max_excess = profile.max_water_mass_kg - profile.neutral_water_mass_kg
        env = RecoveryEnvelope.build(model, 1.5 * profile.limits.rated_depth_m,
                                     max(max_excess, 0.1), delay_s)
        _ENVELOPES[key] = (model, env)
    return _ENVELOPES[key]


class NoReturnGuard:
    def __init__(self, profile: VehicleProfile, calibration: Calibration | None,
                 config: NoReturnConfig | None = None):
        self.cfg = config or NoReturnConfig()
        self.model, self.envelope = envelope_for(profile, calibration, self.cfg.delay_s)
        self.neutral_water_mass_kg = profile.neutral_water_mass_kg
        self.stop_limit_m = profile.limits.rated_depth_m + self.cfg.stop_margin_m
        env = self.envelope
        # largest allowed excess per grid start depth: max_excess_kg(depths[i]) is the one of
        # the next deeper grid point, so it holds for every depth in [depths[i], depths[i+1]]
        self._allowed = np.array([env.max_excess_kg(float(z), self.stop_limit_m)
                                  for z in env.depths_m])
        self._no_return = np.array([env.no_return_depth_m(float(e)) for e in env.excess_kg])
        self._track: deque[tuple[float, float]] = deque()
        self.state = RecoveryState(math.inf, math.inf, 0.0, 0.0, 0.0)

    def velocity_mps(self, depth_std_m: float = 0.0) -> tuple[float, float]:
        """Least-squares slope of the depth over the window and its 1-sigma for readings of
        ``depth_std_m`` [m/s], + down."""
        if len(self._track) < 3:
            return 0.0, math.inf
        t = np.array([p[0] for p in self._track])
        z = np.array([p[1] for p in self._track])
        t = t - t.mean()
        den = float(np.dot(t, t))
        if den <= 0.0:
            return 0.0, math.inf
        return float(np.dot(t, z - z.mean()) / den), depth_std_m / math.sqrt(den)

    def update(self, t_s: float, depth_m: float, water_mass_kg: float,
               depth_std_m: float = 0.0) -> RecoveryState:
        """The allowance and margin at this reading (call once per frame with a valid one)."""
        if not (math.isfinite(depth_m) and math.isfinite(water_mass_kg)):
            return self.state
        track = self._track
        if track and t_s < track[-1][0]:
            track.clear()                    # the clock went back (a restarted simulation)
        track.append((t_s, depth_m))
        while track and t_s - track[0][0] > self.cfg.velocity_window_s:
            track.popleft()
        w, sigma_w = self.velocity_mps(depth_std_m)
        excess = water_mass_kg - self.neutral_water_mass_kg
        sinking = w - 3.0 * sigma_w
        if sinking > 0.0:
            excess = max(excess, self.model.drag_k_kgpm * sinking ** 2
                         / self.model.gravity_mps2)
        env = self.envelope
        z = max(depth_m, 0.0)
        if z > env.depths_m[-1]:
            allowed = 0.0
        else:
            i = int(np.searchsorted(env.depths_m, z, side="right")) - 1
            allowed = float(self._allowed[max(i, 0)])
        margin = math.inf if excess <= 0.0 else self._no_return_depth(excess) - depth_m
        self.state = RecoveryState(allowed - excess, margin, env.stop_depth_m(z, excess),
                                   excess, w)
        return self.state

    def _no_return_depth(self, excess_kg: float) -> float:
        env = self.envelope
        if excess_kg > env.excess_kg[-1]:
            return 0.0
        j = int(np.searchsorted(env.excess_kg, excess_kg, side="left"))
        return float(self._no_return[j])
