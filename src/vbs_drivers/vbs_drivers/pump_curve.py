"""The pump curve the allocator inverts, corrected by a measured flow-vs-voltage calibration.

The vbs_sim pump model gives Q(V, dp) (linear in V, falling with the head dp). A calibration
(paper Fig. 6a) measures the mass rate at a few voltages, each at the head of its step. The
corrected curve keeps the model's head dependence and scales it per voltage:
    Q_cal(V, dp) = Q_model(V, dp) * k(V),   k(V_i) = Q_measured,i / Q_model(V_i, dp_i),
with k piecewise linear between the calibrated voltages (held constant beyond them).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vbs_drivers.allocator import PumpCurve

BISECTION_STEPS = 40   # [-] halvings of the 9-14 V interval: 5 V / 2^40, far below 1 mV


class CalibratedPump:
    """A PumpCurve: the model pump scaled by the measured/model ratio at each voltage."""

    def __init__(self, model: PumpCurve, min_voltage_v: float, max_voltage_v: float,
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
        self.voltages_v = np.asarray(volts)
        self.ratios = np.asarray(ratios)

    def scale(self, voltage_v: float) -> float:
        return float(np.interp(voltage_v, self.voltages_v, self.ratios))

    def flow_m3ps(self, voltage_v: float, dp_pa: float) -> float:
        return self.model.flow_m3ps(voltage_v, dp_pa) * self.scale(voltage_v)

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
