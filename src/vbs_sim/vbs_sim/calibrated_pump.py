"""The pump curve corrected by a measured flow-vs-voltage calibration (paper Fig. 6a).

The model pump (``vbs_sim.pump.Pump``) gives Q(V, dp) (linear in V, falling with the head dp).
A calibration measures the mass rate at a few voltages, each at the head of its step. The
corrected curve keeps the model's head dependence and scales it per voltage:
    Q_cal(V, dp) = Q_model(V, dp) * k(V),   k(V_i) = Q_measured,i / Q_model(V_i, dp_i),
with k piecewise linear between the calibrated voltages (held constant beyond them). The
electrical model (power, current for a given flow) stays the model pump's.
``vbs_sim.pump.pump_model(profile, calibration)`` builds it; nothing else should.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

BISECTION_STEPS = 40   # [-] halvings of the 9-14 V interval: 5 V / 2^40, far below 1 mV


class ModelPump(Protocol):
    """What CalibratedPump takes from the uncalibrated pump model (vbs_sim.pump.Pump)."""

    nominal_voltage_v: float
    shutoff_pressure_pa: float

    def flow_m3ps(self, voltage_v: float, dp_pa: float) -> float: ...

    def electrical_power_w(self, voltage_v: float, flow_m3ps: float, dp_pa: float
                           ) -> float: ...

    def current_a(self, voltage_v: float, flow_m3ps: float, dp_pa: float) -> float: ...


class CalibratedPump:
    """The model pump scaled by the measured/model ratio at each voltage; the same methods
    as ``vbs_sim.pump.Pump`` (a drop-in for the allocator, the circuit, energy estimates)."""

    def __init__(self, model: ModelPump, min_voltage_v: float, max_voltage_v: float,
                 voltages_v: Sequence[float], flows_kgps: Sequence[float],
                 heads_pa: Sequence[float], density_kgpm3: float):
        if not len(voltages_v) == len(flows_kgps) == len(heads_pa) or len(voltages_v) < 2:
            raise ValueError("a pump curve needs >= 2 points of equal-length voltage, flow "
                             "and head lists")
        ratios, volts = [], []
        for v, q, head in sorted(zip(voltages_v, flows_kgps, heads_pa, strict=True)):
            q_model = model.flow_m3ps(v, head) * density_kgpm3
            if q_model > 0.0 and math.isfinite(q):
                volts.append(v)
                ratios.append(abs(q) / q_model)
        if len(volts) < 2:
            raise ValueError("fewer than 2 pump curve points where the model pump flows")
        self.model = model
        self.min_voltage_v, self.max_voltage_v = min_voltage_v, max_voltage_v
        self.nominal_voltage_v = model.nominal_voltage_v
        self.shutoff_pressure_pa = model.shutoff_pressure_pa
        self.voltages_v = np.asarray(volts)
        self.ratios = np.asarray(ratios)

    def scale(self, voltage_v: float) -> float:
        return float(np.interp(voltage_v, self.voltages_v, self.ratios))

    def flow_m3ps(self, voltage_v: float, dp_pa: float) -> float:
        return self.model.flow_m3ps(voltage_v, dp_pa) * self.scale(voltage_v)

    def free_flow_m3ps(self, voltage_v: float) -> float:
        """Flow at zero pressure difference [m^3/s]."""
        return self.flow_m3ps(voltage_v, 0.0)

    def max_flow_m3ps(self, dp_pa: float) -> float:
        return self.flow_m3ps(self.max_voltage_v, dp_pa)

    def min_flow_m3ps(self, dp_pa: float) -> float:
        """Lowest non-zero flow (at V_min) [m^3/s]; below it the pump must be switched off."""
        return self.flow_m3ps(self.min_voltage_v, dp_pa)

    def voltage_for_flow(self, flow_m3ps: float, dp_pa: float) -> float:
        """Inverse by bisection on [min, max] V (the corrected curve rises with V)."""
        q = abs(flow_m3ps)
        lo, hi = self.min_voltage_v, self.max_voltage_v
        if self.flow_m3ps(hi, dp_pa) <= q:
            return hi
        if self.flow_m3ps(lo, dp_pa) >= q:
            return lo
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if self.flow_m3ps(mid, dp_pa) < q:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def electrical_power_w(self, voltage_v: float, flow_m3ps: float, dp_pa: float) -> float:
        """The model pump's electrical power for the (calibrated) flow it delivers [W]."""
        return self.model.electrical_power_w(voltage_v, flow_m3ps, dp_pa)

    def current_a(self, voltage_v: float, flow_m3ps: float, dp_pa: float) -> float:
        return self.model.current_a(voltage_v, flow_m3ps, dp_pa)
