"""Depth / heave-velocity / net-buoyancy estimator: an extended Kalman filter.

State x = [z, w, m_w, delta]:
  z      depth [m], + down            w      heave velocity [m/s], + down
  m_w    ballast water in the tank [kg] (what the flow sensor counts)
  delta  buoyancy bias [kg]: everything the nominal model does not know about the net
         buoyancy (density different from the profile's, mass error, a vertical current or
         other steady force / g). Random walk.
Net buoyancy dB = m_w - m_w_neutral + delta (eq. 14 with the nominal neutral water mass).

Process model (eq. 17-18, nominal parameters of the controller's VehicleModel):
  dw/dt = (g dB - k |w| w) / (m + m_a),   dz/dt = w,   dm_w/dt = rate (commanded or
  measured flow), d(delta)/dt = noise.
Measurements: depth from the pressure sensor (eq. 8-11, quantised), water mass from the
flow-sensor count (m_w follows the count; the count's offset is carried by delta, see
update_water_mass). At the surface the body cannot rise further: the estimate is clamped to
z >= 0, w >= 0 and, while it floats light, the model's acceleration is zero (known limit: a
vehicle filling at the surface, whose reading stays at the sensor's zero, teaches delta a
negative value of ~0.1 kg that the random walk then unlearns).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from vbs_sim.parameters import ParameterError, check_fields, param

from .model import VehicleModel

_Z, _W, _MW, _DELTA = range(4)
_MIN_WATER_VAR_KG2 = 1.0e-8   # [kg^2] floor of a water-mass reading's variance (0.1 g)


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
    initial_depth_var_m2: float = 0.05
    initial_velocity_var_m2ps2: float = 1.0e-3
    initial_water_var_kg2: float = 1.0e-4
    initial_bias_var_kg2: float = param(0.25, "kg^2", 0.0, 10.0, lo_open=True,
                                        doc="prior variance of the buoyancy bias")
    surface_depth_m: float = 0.0             # depth at which the body floats [m]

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
        self.x = np.array([depth_m, 0.0, m_w, bias_kg], dtype=float)
        c = self.cfg
        self.P = np.diag([c.initial_depth_var_m2, c.initial_velocity_var_m2ps2,
                          c.initial_water_var_kg2, c.initial_bias_var_kg2])

    # -- model ------------------------------------------------------------------------
    def _net_buoyancy(self, x: np.ndarray) -> float:
        return x[_MW] - self.model.neutral_water_mass_kg + x[_DELTA]   # eq. 14

    def predict(self, dt_s: float, rate_kg_s: float) -> None:
        """Propagate by dt_s with the ballast flow rate_kg_s (+ into the tank) over it."""
        if dt_s <= 0.0:
            return
        m = self.model
        x = self.x
        inertia = m.inertia_kg
        k = m.drag_k_kgpm
        w = x[_W]
        b = self._net_buoyancy(x)
        accel = m.acceleration_mps2(w, b)                                   # eq. 17
        on_surface = x[_Z] <= self.cfg.surface_depth_m and accel <= 0.0 and w <= 0.0
        dadw = -2.0 * k * abs(w) / inertia
        dadb = m.gravity_mps2 / inertia
        if on_surface:
            accel, dadw, dadb = 0.0, 0.0, 0.0
        x_new = x.copy()
        x_new[_Z] = x[_Z] + dt_s * w + 0.5 * dt_s**2 * accel                # eq. 18
        x_new[_W] = w + dt_s * accel
        x_new[_MW] = x[_MW] + dt_s * rate_kg_s
        F = np.eye(4)
        F[_Z, _W] = dt_s + 0.5 * dt_s**2 * dadw
        F[_Z, _MW] = F[_Z, _DELTA] = 0.5 * dt_s**2 * dadb
        F[_W, _W] = 1.0 + dt_s * dadw
        F[_W, _MW] = F[_W, _DELTA] = dt_s * dadb
        c = self.cfg
        q_a = c.accel_noise_mps2**2 * dt_s
        # white acceleration noise mapped to (z, w)
        Q = np.zeros((4, 4))
        Q[_Z, _Z] = q_a * dt_s**2 / 3.0
        Q[_Z, _W] = Q[_W, _Z] = q_a * dt_s / 2.0
        Q[_W, _W] = q_a
        rate_sd = c.rate_noise_frac * abs(rate_kg_s) + c.rate_noise_kgps
        Q[_MW, _MW] = (rate_sd * dt_s) ** 2
        Q[_DELTA, _DELTA] = c.bias_walk_kg_per_sqrt_s**2 * dt_s
        if x_new[_Z] < self.cfg.surface_depth_m:
            x_new[_Z] = self.cfg.surface_depth_m
            x_new[_W] = max(x_new[_W], 0.0)
        self.x = x_new
        self.P = F @ self.P @ F.T + Q

    # -- measurements -----------------------------------------------------------------
    def _update_scalar(self, index: int, value: float, variance: float, name: str) -> None:
        if not variance > 0.0:
            raise ValueError(f"estimator: {name} variance must be > 0, got {variance}")
        if not np.isfinite(value):
            return
        h = np.zeros(4)
        h[index] = 1.0
        s = float(h @ self.P @ h) + variance
        gain = self.P @ h / s
        self.x = self.x + gain * (value - self.x[index])
        i_kh = np.eye(4) - np.outer(gain, h)
        self.P = i_kh @ self.P @ i_kh.T + variance * np.outer(gain, gain)   # Joseph form

    def update_depth(self, depth_m: float, variance_m2: float) -> None:
        """Depth from the pressure sensor (eq. 11) with its variance [m^2]."""
        self._update_scalar(_Z, depth_m, variance_m2, "depth")

    def update_water_mass(self, mass_kg: float, variance_kg2: float) -> None:
        """Tank water mass from the flow-sensor count with its variance [kg^2].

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
        if self._water_var_last is not None and variance_kg2 > self._water_var_last:
            self.P[_DELTA, _DELTA] += variance_kg2 - self._water_var_last
        if self._water_last is not None and mass_kg != self._water_last:
            # the count moved: where the true mass sits inside the last pulse is new (the
            # filter had averaged the old one into delta)
            self.P[_DELTA, _DELTA] += quant
        self._water_var_last, self._water_last = variance_kg2, mass_kg
        # flow the prediction did not know of (water passes while a valve opens and closes
        # with no pump rate commanded): process noise of m_w sized by the innovation itself
        innovation = mass_kg - self.x[_MW]
        if innovation * innovation > quant:
            self.P[_MW, _MW] += innovation * innovation
        self._update_scalar(_MW, mass_kg, max(quant, _MIN_WATER_VAR_KG2), "water mass")

    @property
    def state(self) -> EstimatorState:
        P = self.P
        var_b = P[_MW, _MW] + P[_DELTA, _DELTA] + 2.0 * P[_MW, _DELTA]
        return EstimatorState(
            depth_m=float(self.x[_Z]), velocity_mps=float(self.x[_W]),
            net_buoyancy_kg=float(self._net_buoyancy(self.x)),
            water_mass_kg=float(self.x[_MW]), buoyancy_bias_kg=float(self.x[_DELTA]),
            depth_var_m2=float(P[_Z, _Z]), velocity_var_m2ps2=float(P[_W, _W]),
            net_buoyancy_var_kg2=float(var_b),
        )
