"""Cascaded PID: depth (PI) -> heave velocity (P) -> net buoyancy (P) -> ballast rate.

Tuning by pole placement on the model linearised at hover: the chain is a triple
integrator z''' = g u / (m + m_a) (eq. 17 with no drag at w = 0). With the loops
  u   = u_r + K_B (dB_cmd - dB)
  dB_cmd = dB_r + ((m + m_a) K_w + 2 k |w_r|) / g * (w_cmd - w)   (drag linearised at w_r)
  w_cmd  = w_r + K_z e + K_i integral(e),  e = z_r - z
the characteristic polynomial is s^4 + K_B s^3 + K_B K_w s^2 + K_B K_w K_z s + K_B K_w K_i;
four poles at -omega give K_B = 4 omega, K_w = 1.5 omega, K_z = 2/3 omega, K_i = omega^2 / 6
with omega = (g u / ((m + m_a) d_lin))^(1/3) (a depth error d_lin saturates the pump), u the
weaker of the fill / drain rates available at the present depth (gain scheduling).
Anti-windup: conditional integration (the integral is frozen while the rate is clipped in
the direction that the integral pushes) and a clamp of the integral's velocity share.
"""
from __future__ import annotations

from dataclasses import dataclass

from vbs_sim.parameters import check_fields, param

from ..config import ControllerConfig
from ..model import VehicleModel
from ..reference import loop_bandwidth_radps
from .base import DepthController


@dataclass(frozen=True)
class CascadedPIDParams:
    """The strategy's own parameters (the node's ``cascaded_pid.*``)."""

    integral_velocity_limit_mps: float = param(0.05, "m/s", 0.0, 1.0,
                                               doc="clamp of the integral's share of w_cmd")
    bandwidth_scale: float = param(1.0, "-", 0.05, 5.0,
                                   doc="multiplies the model-derived bandwidth")

    def __post_init__(self):
        check_fields(self, "cascaded_pid.")


class CascadedPID(DepthController):
    name = "cascaded_pid"
    Params = CascadedPIDParams

    def __init__(self, model: VehicleModel, config: ControllerConfig,
                 params: CascadedPIDParams | None = None):
        params = params or CascadedPIDParams()
        self.integral_velocity_limit_mps = params.integral_velocity_limit_mps
        self.bandwidth_scale = params.bandwidth_scale
        super().__init__(model, config)
        u_nom = model.max_rate_kgps(+1, 0.0, model.neutral_water_mass_kg)
        self._set_gains(self.bandwidth_scale * loop_bandwidth_radps(
            model, u_nom, config.linear_distance_m))

    def _set_gains(self, omega: float) -> None:
        """Four poles at -omega (module docstring)."""
        self.omega = omega
        self.k_b = 4.0 * omega
        self.k_w = 1.5 * omega
        self.k_z = 2.0 / 3.0 * omega
        self.k_i = omega**2 / 6.0

    def _reset_strategy(self) -> None:
        self._integral = 0.0
        self._last_e = 0.0
        self._last_dt = 0.0

    def _feedback(self, dt_s, estimate, ref, drain_max, fill_max) -> float:
        self._set_gains(self.bandwidth_scale * self.scheduled_bandwidth_radps(drain_max,
                                                                              fill_max))
        m = self.model
        g = m.gravity_mps2
        e = ref.depth_m - estimate.depth_m
        self._last_e, self._last_dt = e, dt_s
        w_cmd = ref.velocity_mps + self.k_z * e + self.k_i * self._integral
        gain_b = (m.inertia_kg * self.k_w + 2.0 * m.drag_k_kgpm * abs(ref.velocity_mps)) / g
        b_cmd = ref.net_buoyancy_kg + gain_b * (w_cmd - estimate.velocity_mps)
        return ref.rate_kg_s + self.k_b * (b_cmd - estimate.net_buoyancy_kg)

    def _after_limits(self, u_raw: float, u: float) -> None:
        e = self._last_e
        clipped = u != u_raw
        # integrate unless the rate is clipped and the error would push further into it
        if not (clipped and (e > 0.0) == (u_raw > u)):
            self._integral += e * self._last_dt
        if self.k_i > 0.0:
            cap = self.integral_velocity_limit_mps / self.k_i
            self._integral = min(max(self._integral, -cap), cap)
