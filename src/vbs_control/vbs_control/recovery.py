"""How heavy the controller may make the vehicle at each depth, so that an emergency drain
started at any instant still stops it above the rated depth (issue 10; the no-return depth
of vbs_sim.no_return).

``vbs_sim.no_return.RecoveryEnvelope`` gives the deepest point of an emergency drain (drain
path open, pump at its maximum voltage) that starts ``delay_s`` after now (the firmware
watchdog's time: the host may be dead) from a steady descent at the terminal velocity of the
excess mass dB. ``cap(z)`` = the largest dB whose drain from z stops at or above the stop
limit (the rated depth). Riding exactly at cap(z) is not enough while descending: the cap
falls with depth faster than the pump can drain (e.g. +2.3 kg at 30 m, +0.6 kg at 50 m), so
the controller uses the ADMISSIBLE cap cap*(z) <= cap(z), built from the deepest depth up:
  cap*(z - dz) = min(cap(z - dz), cap*(z) + u_drain(z) dz / v(cap*(z))),
v(b) = sqrt(g b / k) the terminal velocity (eq. 17), u_drain the pump's derated maximum
drain rate there: a vehicle at cap* descending at its terminal velocity can drain fast
enough to stay under cap* all the way down.

No-return depth and margin (published on ControllerStatus and /diagnostics): the shallowest
depth from which a drain cannot stop the present excess (inf when light or never lost),
minus the present depth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from vbs_sim.calibration import Calibration
from vbs_sim.no_return import DEFAULT_DELAY_S, DrainModel, RecoveryEnvelope
from vbs_sim.profile import VehicleProfile, load_profile

from .model import VehicleModel

DRAIN_DERATING = 0.8        # share of the maximum drain rate the admissible cap counts on
# the envelope grid: gram-level near the rated depth, where the hold lives
CAP_STEP_M = 0.5            # [m] depth grid of the cap
CAP_MAX_KG = 2.6            # [kg] largest excess of the cap's grid (the tank's heavy range)
CAP_EXCESS_POINTS = 60      # geometric grid of excess from 2 g


@dataclass(frozen=True)
class HeavinessCap:
    """The admissible heaviness by depth and the no-return look-ups."""

    envelope: RecoveryEnvelope
    depths_m: np.ndarray         # grid of cap*
    cap_kg: np.ndarray           # cap*(depth) [kg] (>= 0)
    stop_limit_m: float          # the drain must stop at or above this [m]

    @classmethod
    def build(cls, model: VehicleModel, drain: DrainModel, envelope: RecoveryEnvelope,
              stop_limit_m: float) -> HeavinessCap:
        depths = np.arange(0.0, float(envelope.depths_m[-1]) + 1e-9, CAP_STEP_M)
        raw = _raw_cap_kg(drain, depths, stop_limit_m, envelope.delay_s)
        cap = raw.copy()
        g, k = model.gravity_mps2, model.drag_k_kgpm
        for i in range(len(depths) - 2, -1, -1):
            b = cap[i + 1]
            v = math.sqrt(g * max(b, 1e-6) / k)
            u = DRAIN_DERATING * model.max_rate_kgps(
                -1, float(depths[i + 1]), model.neutral_water_mass_kg + b)
            cap[i] = min(raw[i], b + u * float(depths[i + 1] - depths[i]) / v)
        return cls(envelope, depths, cap, float(stop_limit_m))

    def cap_at(self, depth_m: float) -> float:
        """cap*(depth) [kg]: the largest net buoyancy (heavy +) the controller may plan."""
        if depth_m <= 0.0:
            return float(self.cap_kg[0])
        i = int(np.searchsorted(self.depths_m, depth_m, side="left"))
        # conservative: the cap of the grid depth at or below this one (it falls with depth)
        return float(self.cap_kg[i]) if i < len(self.depths_m) else 0.0

    def no_return_depth_m(self, excess_kg: float) -> float:
        return self.envelope.no_return_depth_m(excess_kg)

    def margin_m(self, depth_m: float, excess_kg: float) -> float:
        return self.envelope.margin_m(depth_m, excess_kg)


def _raw_cap_kg(drain: DrainModel, depths_m: np.ndarray, stop_limit_m: float,
                delay_s: float) -> np.ndarray:
    """Largest excess whose drain from each depth (steady descent at its terminal velocity,
    the drain after the delay) stops at or above ``stop_limit_m``: the drain model on a
    grid of excess masses fine near zero (gram level near the rated depth, where the hold
    lives), every excess up to it stopping too."""
    excess = np.concatenate(([0.0], np.geomspace(0.002, CAP_MAX_KG, CAP_EXCESS_POINTS)))
    zz, ee = np.meshgrid(depths_m, excess, indexing="ij")
    stops = drain.stop_depths_m(zz, ee, delay_s=delay_s)
    ok = np.cumprod(stops[:, 1:] <= stop_limit_m, axis=1).astype(bool)
    return excess[ok.sum(axis=1)]


_CACHE: dict[tuple, HeavinessCap] = {}


def _build(profile: VehicleProfile, calibration: Calibration | None, stop_limit_m: float,
           delay_s: float) -> HeavinessCap:
    drain = DrainModel.from_profile(profile, calibration)
    return HeavinessCap.build(VehicleModel.from_profile(profile, calibration=calibration),
                              drain, RecoveryEnvelope.build(
                                  drain, 1.5 * profile.limits.rated_depth_m,
                                  max(profile.max_water_mass_kg
                                      - profile.neutral_water_mass_kg, 0.1), delay_s),
                              stop_limit_m)


def heaviness_cap(profile: VehicleProfile | str, *, delay_s: float = DEFAULT_DELAY_S,
                  stop_limit_m: float | None = None,
                  calibration: Calibration | None = None) -> HeavinessCap:
    """The cap for a profile (the rated depth as the stop limit by default). Built in about
    half a second; cached per profile content (the Monte Carlo bench asks for it in every
    run)."""
    if isinstance(profile, str):
        profile = load_profile(profile)
    limit = float(profile.limits.rated_depth_m if stop_limit_m is None else stop_limit_m)
    key = (repr(profile), repr(calibration), limit, float(delay_s))
    if key not in _CACHE:
        if len(_CACHE) >= 8:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _build(profile, calibration, limit, float(delay_s))
    return _CACHE[key]
