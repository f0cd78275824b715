"""Depth / heave-velocity / net-buoyancy estimator: an extended Kalman filter.

State x = [z, w, m_w, delta, epsilon]:
  z      depth [m], + down            w      heave velocity [m/s], + down
  m_w    ballast water in the tank [kg] (what the flow sensor counts)
  delta  buoyancy bias [kg]: everything the nominal model does not know about the net
         buoyancy (density different from the profile's, mass error, a vertical current or
         other steady force / g). Random walk.
  epsilon drag error [-]: the true drag is (1 + epsilon) x the model's k |w| w (eq. 15).
         Without it a drag the model underrates by 20 % read as -0.3 to -0.4 kg of bias at
         0.7 m/s: the dB estimate was that much lighter than the tank's water made the
         vehicle, and the brake had that much more to drain than it believed. It is seen
         only through the speed (w^2): frozen at rest, learnt while the speed changes.
Net buoyancy dB = m_w - m_w_neutral + delta (eq. 14 with the nominal neutral water mass).

Process model (eq. 17-18, nominal parameters of the controller's VehicleModel):
  dw/dt = (g dB - (1 + epsilon) k |w| w) / (m + m_a),   dz/dt = w,   dm_w/dt = rate
  (commanded or measured flow), d(delta)/dt = noise, d(epsilon)/dt = noise.
Measurements: depth from the pressure sensor (eq. 8-11, quantised), water mass from the
flow-sensor count (m_w follows the count; the count's offset is carried by delta, see
update_water_mass).

Surface (the sensor reads the hull top's depth and clamps at its zero: above the surface
the port is in air, and the 10-bit reading at zero gauge is ~0.05 m above zero from the
ADC truncation): a reading at or above ``surface_band_m`` says "at the surface or above",
nothing more, so
- the filter starts from the first valid sample (depth = max(reading, 0), at rest), and a
  reading outside [min_valid_depth_m, max_valid_depth_m] (e.g. a frame of 0 ADC counts,
  -19.9 m) is refused and counted, never fused;
- PINNED: a light or neutral estimate (dB <= 0) at the surface reading the sensor's zero
  floats: its depth is the partial-emergence waterline of dB (VehicleModel.emerged_depth_m,
  <= 0), its velocity 0, and the buoyancy bias is FROZEN (its value and variance kept, no
  correlation with depth or water) because nothing at the surface observes it. The tank
  water still follows the flow count, so dB = m_w - m_w_neutral + delta moves as water is
  pumped; the hull leaves the surface (unpinned) when that dB turns heavy or a reading
  shows it submerged beyond the band;
- unpinned, a reading within the band while the estimate is within it too says nothing
  new (the first centimetres of a descent: the model runs on, the bias is learned once the
  reading leaves the band), and a reading below zero is the clamped sensor: it is fused as
  0 (the hull top at the surface), so an offset never teaches the bias a lightness.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from vbs_sim.heave import eq17_acceleration_mps2
from vbs_sim.parameters import ParameterError, check_fields, param

from .model import VehicleModel

_Z, _W, _MW, _DELTA, _EPS = range(5)
N_STATES = 5
_MIN_WATER_VAR_KG2 = 1.0e-8   # [kg^2] floor of a water-mass reading's variance (0.1 g)
STEP_RELATIVE_SD = 0.1          # a mass step's water is uncertain by this fraction of it


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise levels of the filter (SI; standard deviations unless named var). The ``param()``
    fields are the node's ``estimator.*`` parameters; the initial variances of depth,
    velocity and water and the surface depth are fixed here."""

    accel_noise_mps2: float = param(2.0e-4, "m/s^2", 0.0, 1.0, lo_open=True,
                                    doc="unmodelled heave acceleration (white)")
    rate_noise_frac: float = param(0.05, "-", 0.0, 1.0, lo_open=True,
                                   doc="flow-rate error as a fraction of the rate")
    rate_noise_kgps: float = param(5.0e-4, "kg/s", 0.0, 0.1, lo_open=True,
                                   doc="flow-rate error floor")
    bias_walk_kg_per_sqrt_s: float = param(2.0e-4, "kg/sqrt(s)", 0.0, 1.0, lo_open=True,
                                           doc="random walk of the buoyancy bias")
    depth_noise_floor_m: float = param(0.06, "m", 0.0, 10.0,
                                       doc="the filter fuses a depth with at least this "
                                           "1-sigma (its tuning; the 16x reading's own is "
                                           "~0.024 m)")
    initial_depth_var_m2: float = 0.05
    initial_velocity_var_m2ps2: float = 1.0e-3
    initial_water_var_kg2: float = 1.0e-4
    initial_bias_var_kg2: float = param(0.25, "kg^2", 0.0, 10.0, lo_open=True,
                                        doc="prior variance of the buoyancy bias")
    drag_error_sd: float = param(0.2, "-", 0.0, 2.0,
                                 doc="prior sd of the drag error epsilon (true drag / "
                                     "model's - 1); 0 = the model's drag taken as exact")
    drag_walk_per_sqrt_s: float = param(0.0, "1/sqrt(s)", 0.0, 1.0,
                                        doc="random walk of the drag error (0: a constant "
                                            "of the hull, learnt once)")
    surface_depth_m: float = 0.0             # depth at which the body floats [m]
    surface_band_m: float = param(0.15, "m", 0.0, 2.0,
                                  doc="a reading shallower than this is the sensor at its "
                                      "zero (surface)")
    min_valid_depth_m: float = param(-1.0, "m", -100.0, 0.0,
                                     doc="readings shallower than this are refused (out of "
                                         "the transducer's range)")
    max_valid_depth_m: float = param(200.0, "m", 1.0, 12000.0,
                                     doc="readings deeper than this are refused")
    pin_speed_mps: float = 0.05              # pinned only below this downward speed [m/s]

    def __post_init__(self):
        check_fields(self, "estimator.")
        for name in ("initial_depth_var_m2", "initial_velocity_var_m2ps2",
                     "initial_water_var_kg2"):
            if not getattr(self, name) > 0.0:
                raise ParameterError(f"estimator.{name} = {getattr(self, name)!r} must be > 0")


@dataclass(frozen=True)
class EstimatorState:
    """The estimate; variances are the filter's own (diagonal of P)."""

    depth_m: float
    velocity_mps: float
    net_buoyancy_kg: float
    water_mass_kg: float
    buoyancy_bias_kg: float
    depth_var_m2: float
    velocity_var_m2ps2: float
    net_buoyancy_var_kg2: float
    pinned: bool = False           # floating at the surface, bias frozen
    drag_scale: float = 1.0        # the drag estimate / the model's: 1 + epsilon [-]
    drag_scale_sd: float = 0.0     # its standard deviation [-]


class DepthEstimator:
    """EKF of depth, heave velocity, tank water mass and a buoyancy bias."""

    def __init__(self, profile=None, *, model: VehicleModel | None = None,
                 initial_depth_m: float = 0.0, initial_water_mass_kg: float | None = None,
                 initial_bias_kg: float = 0.0, **cfg):
        if model is None:
            if profile is None:
                raise ValueError("DepthEstimator: give a profile or a model")
            model = VehicleModel.from_profile(profile)
        self.model = model
        self.cfg = EstimatorConfig(**cfg)
        self.reset(initial_depth_m, initial_water_mass_kg, initial_bias_kg)

    def reset(self, depth_m: float = 0.0, water_mass_kg: float | None = None,
              bias_kg: float = 0.0) -> None:
        m_w = self.model.neutral_water_mass_kg if water_mass_kg is None else water_mass_kg
        self._water_var_last: float | None = None
        self._water_last: float | None = None
        self.x = np.array([depth_m, 0.0, m_w, bias_kg, 0.0], dtype=float)
        c = self.cfg
        self.P = np.diag([c.initial_depth_var_m2, c.initial_velocity_var_m2ps2,
                          c.initial_water_var_kg2, c.initial_bias_var_kg2,
                          max(c.drag_error_sd, 1e-6) ** 2])
        self.started = False               # a valid depth sample has been fused
        self._steps_pending = False        # mass steps the flow count has not resolved
        self._count_dir = 0                # +1 / -1: the way the count last moved
        self._count_reversals = 0          # reversals of it since the steps began
        self.pinned = False                # floating at the surface (module docstring)
        self.rejected_depth_samples = 0    # readings outside the valid range
        self._frozen_bias = (bias_kg, c.initial_bias_var_kg2)

    # -- the surface ----------------------------------------------------------------------
    def _pin(self) -> None:
        self.pinned = True
        self._frozen_bias = (float(self.x[_DELTA]), float(self.P[_DELTA, _DELTA]))
        self._apply_pin()

    def _apply_pin(self) -> None:
        """Floating: waterline of dB, at rest, bias as frozen, no correlations of them."""
        bias, bias_var = self._frozen_bias
        self.x[_DELTA] = bias
        self.x[_Z] = self.model.emerged_depth_m(self._net_buoyancy(self.x))
        self.x[_W] = 0.0
        for i, var in ((_Z, self.cfg.initial_depth_var_m2 * 1e-2),
                       (_W, self.cfg.initial_velocity_var_m2ps2 * 1e-2), (_DELTA, bias_var)):
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
            self.P[i, i] = var

    def _unpin(self) -> None:
        self.pinned = False
        self.x[_Z] = max(self.x[_Z], self.cfg.surface_depth_m)

    # -- model ------------------------------------------------------------------------
    @staticmethod
    def _drag_scale(x: np.ndarray) -> float:
        """1 + epsilon, kept positive (true drag / the model's)."""
        return max(1.0 + float(x[_EPS]), 0.1)

    def _net_buoyancy(self, x: np.ndarray) -> float:
        return x[_MW] - self.model.neutral_water_mass_kg + x[_DELTA]   # eq. 14

    def predict(self, dt_s: float, rate_kg_s: float, step_kg: float = 0.0) -> None:
        """Propagate by dt_s with the ballast flow rate_kg_s (+ into the tank) over it;
        ``step_kg``: a timed mass step's water over it (vbs_control.step_ramp; uncertain
        as in ``add_water_step``)."""
        if dt_s <= 0.0:
            if step_kg:
                self.add_water_step(step_kg)
            return
        if step_kg:
            rate_kg_s += step_kg / dt_s
            self.P[_MW, _MW] += (STEP_RELATIVE_SD * step_kg) ** 2
            self._steps_pending = True
        if self.pinned:
            self._predict_pinned(dt_s, rate_kg_s)
            return
        m = self.model
        x = self.x
        inertia = m.inertia_at_kg(x[_MW])           # the tank's water is part of m (eq. 15)
        k0 = m.drag_k_kgpm
        k = k0 * self._drag_scale(x)
        w = x[_W]
        b = self._net_buoyancy(x)
        accel = eq17_acceleration_mps2(w, b, m.gravity_mps2, k, inertia)   # eq. 17
        on_surface = x[_Z] <= self.cfg.surface_depth_m and accel <= 0.0 and w <= 0.0
        dadw = -2.0 * k * abs(w) / inertia
        dadb = m.gravity_mps2 / inertia
        dade = -k0 * abs(w) * w / inertia
        if on_surface:
            accel, dadw, dadb, dade = 0.0, 0.0, 0.0, 0.0
        x_new = x.copy()
        x_new[_Z] = x[_Z] + dt_s * w + 0.5 * dt_s**2 * accel                # eq. 18
        x_new[_W] = w + dt_s * accel
        x_new[_MW] = x[_MW] + dt_s * rate_kg_s
        F = np.eye(N_STATES)
        F[_Z, _W] = dt_s + 0.5 * dt_s**2 * dadw
        F[_Z, _MW] = F[_Z, _DELTA] = 0.5 * dt_s**2 * dadb
        F[_Z, _EPS] = 0.5 * dt_s**2 * dade
        F[_W, _W] = 1.0 + dt_s * dadw
        F[_W, _MW] = F[_W, _DELTA] = dt_s * dadb
        F[_W, _EPS] = dt_s * dade
        c = self.cfg
        q_a = c.accel_noise_mps2**2 * dt_s
        # white acceleration noise mapped to (z, w)
        Q = np.zeros((N_STATES, N_STATES))
        Q[_Z, _Z] = q_a * dt_s**2 / 3.0
        Q[_Z, _W] = Q[_W, _Z] = q_a * dt_s / 2.0
        Q[_W, _W] = q_a
        rate_sd = c.rate_noise_frac * abs(rate_kg_s) + c.rate_noise_kgps
        Q[_MW, _MW] = (rate_sd * dt_s) ** 2
        Q[_DELTA, _DELTA] = c.bias_walk_kg_per_sqrt_s**2 * dt_s
        if c.drag_error_sd > 0.0:
            Q[_EPS, _EPS] = c.drag_walk_per_sqrt_s**2 * dt_s
        if x_new[_Z] < self.cfg.surface_depth_m:
            x_new[_Z] = self.cfg.surface_depth_m
            x_new[_W] = max(x_new[_W], 0.0)
        self.x = x_new
        self.P = F @ self.P @ F.T + Q

    def _predict_pinned(self, dt_s: float, rate_kg_s: float) -> None:
        """Floating: only the tank water moves (and its variance grows); the hull leaves
        the surface when the water makes it heavy."""
        c = self.cfg
        self.x[_MW] += dt_s * rate_kg_s
        rate_sd = c.rate_noise_frac * abs(rate_kg_s) + c.rate_noise_kgps
        self.P[_MW, _MW] += (rate_sd * dt_s) ** 2
        if self._net_buoyancy(self.x) > 0.0:
            self._apply_pin()
            self._unpin()
        else:
            self._apply_pin()

    # -- measurements -----------------------------------------------------------------
    def _bound_variance(self, index: int, variance: float) -> None:
        """Scale state ``index``'s row and column of P so its variance is at most
        ``variance`` (its correlations kept: P stays positive definite)."""
        if self.P[index, index] > variance:
            f = float(np.sqrt(variance / self.P[index, index]))
            self.P[index, :] *= f
            self.P[:, index] *= f

    def _update_scalar(self, index: int, value: float, variance: float, name: str) -> None:
        if not variance > 0.0:
            raise ValueError(f"estimator: {name} variance must be > 0, got {variance}")
        if not np.isfinite(value):
            return
        h = np.zeros(N_STATES)
        h[index] = 1.0
        s = float(h @ self.P @ h) + variance
        gain = self.P @ h / s
        self.x = self.x + gain * (value - self.x[index])
        i_kh = np.eye(N_STATES) - np.outer(gain, h)
        self.P = i_kh @ self.P @ i_kh.T + variance * np.outer(gain, gain)   # Joseph form

    def update_depth(self, depth_m: float, variance_m2: float) -> None:
        """Depth from the pressure sensor (eq. 11) with its variance [m^2], fused with at
        least ``depth_noise_floor_m`` (the filter's tuning: its noise levels and the hold
        were tuned with the 16x reading's variance taken as one count^2 / 12 + the noise's
        / 16, 0.0595 m; the driver now reports the reading's own, ~0.024 m: fused as that,
        the 60 s hold windows of bench-hold's runs had 0.082 m RMS / 10.0 valve edges a
        minute at 30 m and 0.098 / 8.0 at 59.5 m, against 0.090 / 6.7 and 0.094 / 5.7 with
        the floor); the surface and the first sample as the module docstring says."""
        if not variance_m2 > 0.0:
            raise ValueError(f"estimator: depth variance must be > 0, got {variance_m2}")
        c = self.cfg
        variance_m2 = max(variance_m2, c.depth_noise_floor_m ** 2)
        if not (np.isfinite(depth_m) and c.min_valid_depth_m <= depth_m <= c.max_valid_depth_m):
            self.rejected_depth_samples += 1
            return
        at_zero = depth_m <= c.surface_band_m
        if not self.started:
            self.started = True
            self.x[_Z], self.x[_W] = max(depth_m, c.surface_depth_m), 0.0
            self.P[_Z, :] = self.P[:, _Z] = 0.0
            self.P[_Z, _Z] = variance_m2
        b = self._net_buoyancy(self.x)
        if self.pinned:
            if at_zero and b <= 0.0:
                self._apply_pin()
                return                       # the reading says only "at the surface"
            self._unpin()
        elif (at_zero and b <= 0.0 and self.x[_Z] <= c.surface_band_m
              and self.x[_W] <= c.pin_speed_mps):
            self._pin()
            return
        if at_zero and self.x[_Z] <= c.surface_band_m:
            # leaving (or reaching) the surface: the reading only says "within the band",
            # which the estimate agrees with; fusing its noise would teach the bias (prior
            # variance: nothing observed it while pinned) the first centimetres' jitter
            return
        # the sensor clamps at its zero: a reading above the surface is the surface
        self._update_scalar(_Z, max(depth_m, c.surface_depth_m), variance_m2, "depth")

    def update_water_mass(self, mass_kg: float, variance_kg2: float,
                          ahead_kg: float = 0.0) -> None:
        """Tank water mass from the flow-sensor count with its variance [kg^2].
        ``ahead_kg``: the water the ballast flow adds between the estimate's time and the
        count's (a count stamped one period after the last depth sample, while water
        flows: that period's flow), so the count is compared with the water at its own
        time (else a fill's count, one period ahead, makes the model's acceleration too
        large and the bias absorbs it: -8 g while filling, +10 g while draining).

        The count's error is a random walk (each pulse adds a little) on top of the initial
        tank content's uncertainty: an OFFSET of every later reading, which in eq. 14 is
        indistinguishable from the buoyancy bias. Treating the driver's (absolute) variance
        as fresh noise at every reading would make the filter ignore the precise pulse
        increments and follow its own rate prediction instead. So the state m_w follows
        the count (reading variance: the count's quantisation, one pulse uniform, p^2/12)
        and the offset lives in delta: the initial uncertainty is in delta's prior, and the
        growth of the driver's variance since the previous reading is added to delta's
        variance (the pulses' random walk)."""
        if not variance_kg2 > 0.0:
            raise ValueError(f"estimator: water mass variance must be > 0, got {variance_kg2}")
        if not np.isfinite(mass_kg):
            return
        quant = self.model.flow_pulse_mass_kg ** 2 / 12.0
        added = 0.0
        if self._water_var_last is not None and variance_kg2 > self._water_var_last:
            added += variance_kg2 - self._water_var_last
        if self._water_last is not None and mass_kg != self._water_last:
            moved = 1 if mass_kg > self._water_last else -1
            self._count_reversals += self._count_dir == -moved
            self._count_dir = moved
            # the count moved: where the true mass sits inside the last pulse is new (the
            # filter had averaged the old one into delta)
            added += quant
        self.P[_DELTA, _DELTA] += added
        if self.pinned:                      # frozen, but the count's offset still grows
            self._frozen_bias = (self._frozen_bias[0], self._frozen_bias[1] + added)
        self._water_var_last, self._water_last = variance_kg2, mass_kg
        # flow the prediction did not know of (water passes while a valve opens and closes
        # with no pump rate commanded): process noise of m_w sized by the innovation itself
        innovation = mass_kg - ahead_kg - self.x[_MW]
        pulse = self.model.flow_pulse_mass_kg
        # the count's resolution: a pulse; and a flow that reverses (the proof's drain and
        # refill) leaves the pulse the wheel had begun counted the other way: the count's
        # offset moves by up to a pulse (in the simulated graph the count ended 2 pulses
        # off the truth after a proof, and the estimate with it: dB 4.5 g wrong)
        tol = pulse * (1 + min(self._count_reversals, 1))
        if self._steps_pending and abs(innovation) <= tol:
            # a step (add_water_step) the count cannot resolve: the count only bounds the
            # water to within ``tol`` of it, so the estimate (inside that interval) stays;
            # but its uncertainty is no more than the interval's (uniform: tol^2/3). Else a
            # long step's 10 % (a landing's 110 g: 11 g) stayed in m_w's variance, and the
            # depth noise moved dB by +-4 g in the seconds after it
            self._bound_variance(_MW, tol * tol / 3.0)
            if self._count_reversals:
                # past half a pulse the difference is the count's new offset, not water:
                # m_w (the count's frame) takes it and delta the opposite, dB unchanged
                # (left in m_w, the next pulse counted made it news at once: +8 g of dB)
                shift = innovation - min(max(innovation, -0.5 * pulse), 0.5 * pulse)
                self.x[_MW] += shift
                self.x[_DELTA] -= shift
        else:
            self._steps_pending, self._count_reversals = False, 0
            if innovation * innovation > quant:
                self.P[_MW, _MW] += innovation * innovation
            self._update_scalar(_MW, mass_kg - ahead_kg, max(quant, _MIN_WATER_VAR_KG2),
                                "water mass")
        if self.pinned:
            self._apply_pin()               # the bias stays frozen; dB follows the water

    def add_water_step(self, mass_kg: float, relative_sd: float = STEP_RELATIVE_SD) -> None:
        """A mass step the driver carried out (BallastCommand.MODE_MASS_STEP, its model
        estimate, + fills): a known input to the tank water, uncertain by ``relative_sd``
        of itself (the flow count, 2.3 g a pulse, cannot resolve a gram-level step)."""
        if not np.isfinite(mass_kg) or mass_kg == 0.0:
            return
        self.x[_MW] += mass_kg
        self.P[_MW, _MW] += (relative_sd * mass_kg) ** 2
        self._steps_pending = True
        if self.pinned:
            self._apply_pin()

    @property
    def state(self) -> EstimatorState:
        P = self.P
        var_b = P[_MW, _MW] + P[_DELTA, _DELTA] + 2.0 * P[_MW, _DELTA]
        return EstimatorState(
            depth_m=float(self.x[_Z]), velocity_mps=float(self.x[_W]),
            net_buoyancy_kg=float(self._net_buoyancy(self.x)),
            water_mass_kg=float(self.x[_MW]), buoyancy_bias_kg=float(self.x[_DELTA]),
            depth_var_m2=float(P[_Z, _Z]), velocity_var_m2ps2=float(P[_W, _W]),
            net_buoyancy_var_kg2=float(var_b), pinned=self.pinned,
            drag_scale=self._drag_scale(self.x),
            drag_scale_sd=float(np.sqrt(max(P[_EPS, _EPS], 0.0))),
        )
