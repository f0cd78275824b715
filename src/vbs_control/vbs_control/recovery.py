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

The stopping-distance envelope (``StopEnvelope``, the loop's ``max_stop_distance_m``; 0 =
off) is the same construction with a stop limit that moves with the vehicle: the largest
heaviness whose drain (the same delay, from the terminal velocity) stops at most the
distance below the present depth, and the largest lightness whose fill (vbs_sim.no_return
with ``direction=-1``) stops an ascent at most the distance above it (none within the
distance of the surface: the surface stops it), each made admissible the same way (the
lightness cap falls as the vehicle rises: the fill is slower shallow). A cancel's full-rate
brake then stops within the distance of the depth at cancel, wherever it comes.
"""
from __future__ import annotations

import math
from collections.abc import Callable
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
ENVELOPE_EXCESS_POINTS = 120  # the stop envelope's (steps of ~6 %: its cap is a speed limit)
# the drain model's 0.1 s Euler steps stop ~1.5-2 % short of the plant's RK4 (a stop from
# the cap at 6 m: 3.00 m in the model, 3.05 m on vbs_sim.Plant): the envelope plans for
# this share of the distance (tests/test_stop_envelope checks the plant)
ENVELOPE_DISTANCE_SHARE = 0.96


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
        return cls(envelope, depths, _admissible(model, depths, raw, 1), float(stop_limit_m))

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


@dataclass(frozen=True)
class StopEnvelope:
    """The stopping-distance envelope (module docstring): |dB| caps by depth [kg] (inf:
    no limit there) so that a full-rate brake started ``delay_s`` from now stops within
    ``distance_m`` of the present depth."""

    distance_m: float
    depths_m: np.ndarray
    heavy_kg: np.ndarray         # descending: the largest heaviness (heavy +) [kg]
    light_kg: np.ndarray         # ascending: the largest lightness (light +) [kg]

    @classmethod
    def build(cls, model: VehicleModel, drain: DrainModel, distance_m: float,
              max_depth_m: float, delay_s: float,
              max_excess_kg: float = CAP_MAX_KG) -> StopEnvelope:
        depths = np.arange(0.0, max_depth_m + 1e-9, CAP_STEP_M)
        caps = []
        for direction in (1, -1):
            limit = depths + direction * ENVELOPE_DISTANCE_SHARE * distance_m
            raw = _raw_cap_kg(drain, depths, limit, delay_s,
                              direction, max_excess_kg, ENVELOPE_EXCESS_POINTS)
            caps.append(_admissible(model, depths, raw, direction))
        return cls(float(distance_m), depths, caps[0], caps[1])

    def _at(self, caps: np.ndarray, depth_m: float) -> float:
        # conservative: the smaller cap of the grid depths either side of this one
        i = int(np.searchsorted(self.depths_m, max(depth_m, 0.0), side="left"))
        if i >= len(self.depths_m):
            return 0.0
        return float(min(caps[i], caps[max(i - 1, 0)]))

    def heavy_at(self, depth_m: float) -> float:
        """The largest net buoyancy (heavy +) to plan at this depth [kg]."""
        return self._at(self.heavy_kg, depth_m)

    def light_at(self, depth_m: float) -> float:
        """The largest lightness (light +, a net buoyancy of minus this) to plan [kg]."""
        return self._at(self.light_kg, depth_m)


def planning_caps(cap: HeavinessCap | None, envelope: StopEnvelope | None
                  ) -> tuple[Callable[[float], float] | None, Callable[[float], float] | None]:
    """(heaviness cap, lightness cap) by depth for the controller (set_heavy_cap /
    set_light_cap): the no-return cap, tightened by the envelope when it is on."""
    if envelope is None:
        return (cap.cap_at if cap is not None else None), None
    if cap is None:
        return envelope.heavy_at, envelope.light_at
    return (lambda z: min(cap.cap_at(z), envelope.heavy_at(z))), envelope.light_at


def _admissible(model: VehicleModel, depths: np.ndarray, raw: np.ndarray,
                direction: int) -> np.ndarray:
    """cap* from the raw cap (module docstring): built from the far end of the motion
    (the deepest depth for a descent, draining; the surface for an ascent, filling) so that
    a vehicle at cap* moving at its terminal velocity can move its ballast fast enough to
    stay under it. An infinite cap (no limit) stays infinite."""
    cap = raw.copy()
    g, k = model.gravity_mps2, model.drag_k_kgpm
    order = range(len(depths) - 2, -1, -1) if direction > 0 else range(1, len(depths))
    for i in order:
        j = i + 1 if direction > 0 else i - 1        # the next grid depth along the motion
        b = cap[j]
        if not math.isfinite(b):
            continue
        v = math.sqrt(g * max(b, 1e-6) / k)
        u = DRAIN_DERATING * model.max_rate_kgps(
            -direction, float(depths[j]), model.neutral_water_mass_kg + direction * b)
        cap[i] = min(raw[i], b + u * abs(float(depths[j] - depths[i])) / v)
    return cap


def _raw_cap_kg(drain: DrainModel, depths_m: np.ndarray, stop_limit_m,
                delay_s: float, direction: int = 1, max_excess_kg: float | None = None,
                points: int = CAP_EXCESS_POINTS) -> np.ndarray:
    """Largest excess whose drain from each depth (steady descent at its terminal velocity,
    the drain after the delay) stops at or above ``stop_limit_m`` (a depth, or one per
    depth): the drain model on a grid of excess masses fine near zero (gram level near the
    rated depth, where the hold lives), every excess up to it stopping too.
    ``direction=-1``: the lightness whose fill stops an ascent at or below the limit.
    ``max_excess_kg`` given: that grid's top, and inf where every excess stops (no limit)."""
    top = CAP_MAX_KG if max_excess_kg is None else max_excess_kg
    excess = np.concatenate(([0.0], np.geomspace(0.002, top, points)))
    zz, ee = np.meshgrid(depths_m, excess, indexing="ij")
    stops = drain.stop_depths_m(zz, ee, delay_s=delay_s, direction=direction)
    limit = np.asarray(stop_limit_m, dtype=float).reshape(-1, 1) if np.ndim(stop_limit_m) \
        else stop_limit_m
    within = stops[:, 1:] <= limit if direction > 0 else stops[:, 1:] >= limit
    ok = np.cumprod(within, axis=1).astype(bool)
    cap = excess[ok.sum(axis=1)]
    if max_excess_kg is not None:
        cap = np.where(ok.all(axis=1), math.inf, cap)
    return cap


_CACHE: dict[tuple, HeavinessCap | StopEnvelope] = {}


def _cached(key: tuple, build):
    if key not in _CACHE:
        if len(_CACHE) >= 8:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = build()
    return _CACHE[key]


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
    return _cached(key, lambda: _build(profile, calibration, limit, float(delay_s)))


def stop_envelope(profile: VehicleProfile | str, distance_m: float, *,
                  delay_s: float = DEFAULT_DELAY_S,
                  calibration: Calibration | None = None) -> StopEnvelope | None:
    """The stopping-distance envelope for a profile (None when ``distance_m`` <= 0: off),
    over the depths of the no-return cap; cached like it."""
    if distance_m <= 0.0:
        return None
    if isinstance(profile, str):
        profile = load_profile(profile)
    key = ("stop", repr(profile), repr(calibration), float(distance_m), float(delay_s))

    def build() -> StopEnvelope:
        model = VehicleModel.from_profile(profile, calibration=calibration)
        lo, hi = model.buoyancy_limits_kg            # the tank's whole light and heavy range
        return StopEnvelope.build(model, DrainModel.from_profile(profile, calibration),
                                  float(distance_m), 1.5 * profile.limits.rated_depth_m,
                                  float(delay_s), max(-lo, hi, 0.1))
    return _cached(key, build)
