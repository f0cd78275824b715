"""Model-based sliding-mode controller on the heave chain (eq. 17-18).

Tracking error e = z - z_r; with a = eq. 17 evaluated on the estimate, the sliding variable
    s = (a - a_r) + 2 lambda (w - w_r) + lambda^2 e
makes the error decay with a double pole at -lambda on s = 0. From eq. 17,
da/dt = (g u - 2 k |w| a) / (m + m_a), so the equivalent control that keeps ds/dt = 0 and
the reaching term give
    u = 2 k |w| a / g + (m + m_a) / g * (j_r - 2 lambda (a - a_r) - lambda^2 (w - w_r)
                                         - eta sat(s / phi)).
Tuning from the model: lambda = omega = (g u / ((m + m_a) d_lin))^(1/3), u the weaker of
the fill / drain rates available at the present depth (gain scheduling); eta is the
jerk the reaching term may command, a fraction ``robust_fraction`` of the pump's
g u / (m + m_a) (it covers the +-20 % mass/drag errors); the boundary layer
phi = eta / (3 lambda) makes the loop linear near s = 0 with a third pole at -3 lambda
(no chattering of the ballast command). No integrator: the estimator's buoyancy bias gives
the steady-state correction, so there is nothing to wind up.
"""
from __future__ import annotations

from dataclasses import dataclass

from vbs_sim.parameters import check_fields, param

from ..config import ControllerConfig
from ..model import VehicleModel
from ..reference import loop_bandwidth_radps
from .base import DepthController


@dataclass(frozen=True)
class SlidingModeParams:
    """The strategy's own parameters (the node's ``sliding_mode.*``)."""

    robust_fraction: float = param(0.5, "-", 0.0, 2.0, lo_open=True,
                                   doc="reaching jerk / pump jerk g u_max/(m+m_a)")
    bandwidth_scale: float = param(1.0, "-", 0.05, 5.0,
                                   doc="multiplies the model-derived bandwidth")

    def __post_init__(self):
        check_fields(self, "sliding_mode.")


class SlidingMode(DepthController):
    name = "sliding_mode"
    Params = SlidingModeParams

    def __init__(self, model: VehicleModel, config: ControllerConfig,
                 params: SlidingModeParams | None = None):
        params = params or SlidingModeParams()
        self.robust_fraction = params.robust_fraction
        self.bandwidth_scale = params.bandwidth_scale
        super().__init__(model, config)
        u_nom = model.max_rate_kgps(+1, 0.0, model.neutral_water_mass_kg)
        self._set_gains(u_nom)

    def _set_gains(self, u_kgps: float) -> None:
        m = self.model
        self.lam = self.bandwidth_scale * loop_bandwidth_radps(m, u_kgps,
                                                               self.cfg.linear_distance_m)
        self.eta = self.robust_fraction * m.gravity_mps2 * u_kgps / m.inertia_kg  # [m/s^3]
        self.phi = self.eta / (3.0 * self.lam)                                   # [m/s^2]

    def _feedback(self, dt_s, estimate, ref, drain_max, fill_max) -> float:
        rates = [r for r in (drain_max, fill_max) if r > 0.0]
        if rates:
            self._set_gains(min(rates))       # gain scheduling on the weaker rate here
        m = self.model
        g, inertia, k = m.gravity_mps2, m.inertia_kg, m.drag_k_kgpm
        w = estimate.velocity_mps
        a = m.acceleration_mps2(w, estimate.net_buoyancy_kg)
        e = estimate.depth_m - ref.depth_m
        de = w - ref.velocity_mps
        dde = a - ref.acceleration_mps2
        lam = self.lam
        s = dde + 2.0 * lam * de + lam * lam * e
        sat = max(-1.0, min(1.0, s / self.phi))
        jerk = ref.jerk_mps3 - 2.0 * lam * dde - lam * lam * de - self.eta * sat
        return 2.0 * k * abs(w) * a / g + inertia / g * jerk
