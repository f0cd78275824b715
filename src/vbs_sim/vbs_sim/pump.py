"""12 V diaphragm positive-displacement pump (paper section 4.2).

Pump curve (assumed piecewise linear, a first-order model of a demand diaphragm PDP):
    Q(V, dp) = Q_free(V) * (1 - (1 - f) dp / dp_shutoff)    for 0 <= dp < dp_shutoff
             = 0                                             for dp >= dp_shutoff
    Q_free(V) = Q_rated * V / V_nom            for V_min <= V <= V_max (clipped at V_max)
              = 0                               for V < V_min (motor stalls)
where dp = p_outlet - p_inlet is the pressure difference the pump works against (fill:
tank air - sea; drain: sea - tank air) and dp_shutoff = 6.8 bar is where its pressure switch
stops it; f = ``flow_fraction_at_shutoff`` is the fraction of the free flow still delivered
just below the switch (f = 0: linear to zero; such pumps typically still give about half
their open flow at the switch setting). At dp < 0 (assisted) the curve stays at Q_free: the extra flow pushed through the
check valves is the passive path flow (``valves.py``).

Electrical model (assumed): P_el = V * I_0 + Q * max(dp, 0) / eta_h, i.e. a no-load current
I_0 plus hydraulic power over a hydraulic efficiency; current I = P_el / V.

``pump_model(profile, calibration=None)`` is the one factory of the pump curve that the
plant, the driver (allocator and energy estimate) and the controller's model use: this model,
or, when the calibration record holds a measured curve (Fig. 6a), that curve
(``vbs_sim.calibrated_pump``). Change the curve here and every user follows.
"""
from __future__ import annotations

from vbs_sim.calibrated_pump import CalibratedPump
from vbs_sim.calibration import Calibration
from vbs_sim.profile import VehicleProfile
from vbs_sim.profile_schema import PumpParams

LPM_PER_M3PS = 60_000.0


class Pump:
    """``Pump(profile)`` or ``Pump(profile.pump)``: the pump curve, its inverse and power."""

    __slots__ = ("rated_flow_m3ps", "nominal_voltage_v", "min_voltage_v", "max_voltage_v",
                 "shutoff_pressure_pa", "flow_fraction_at_shutoff", "no_load_current_a",
                 "hydraulic_efficiency", "_droop")

    def __init__(self, source: PumpParams | VehicleProfile):
        pump = source.pump if isinstance(source, VehicleProfile) else source
        self.rated_flow_m3ps = pump.rated_flow_lpm / LPM_PER_M3PS
        self.nominal_voltage_v = pump.nominal_voltage_v
        self.min_voltage_v = pump.min_voltage_v
        self.max_voltage_v = pump.max_voltage_v
        self.shutoff_pressure_pa = pump.shutoff_pressure_pa
        self.flow_fraction_at_shutoff = pump.flow_fraction_at_shutoff
        self._droop = (1.0 - pump.flow_fraction_at_shutoff) / pump.shutoff_pressure_pa
        self.no_load_current_a = pump.no_load_current_a
        self.hydraulic_efficiency = pump.hydraulic_efficiency

    def free_flow_m3ps(self, voltage_v: float) -> float:
        """Flow at zero pressure difference [m^3/s]."""
        if voltage_v < self.min_voltage_v:
            return 0.0
        v = voltage_v if voltage_v < self.max_voltage_v else self.max_voltage_v
        return self.rated_flow_m3ps * v / self.nominal_voltage_v

    def flow_m3ps(self, voltage_v: float, dp_pa: float) -> float:
        """Delivered flow [m^3/s] (>= 0) at a supply voltage against dp = p_out - p_in [Pa]."""
        q = self.free_flow_m3ps(voltage_v)
        if dp_pa <= 0.0:
            return q
        if dp_pa >= self.shutoff_pressure_pa:
            return 0.0                               # pressure switch open
        return q * (1.0 - self._droop * dp_pa)

    def max_flow_m3ps(self, dp_pa: float) -> float:
        return self.flow_m3ps(self.max_voltage_v, dp_pa)

    def min_flow_m3ps(self, dp_pa: float) -> float:
        """Lowest non-zero flow (at V_min) [m^3/s]; below it the pump must be switched off."""
        return self.flow_m3ps(self.min_voltage_v, dp_pa)

    def voltage_for_flow(self, flow_m3ps: float, dp_pa: float) -> float:
        """Inverse pump curve: the voltage giving ``flow_m3ps`` against ``dp_pa``.

        Clipped to [min_voltage_v, max_voltage_v]; returns max_voltage_v when the flow is
        out of reach (dp >= shutoff) and min_voltage_v for flows below the V_min flow (the
        caller decides whether to switch the pump off). Negative flows are treated as their
        magnitude (direction is chosen by the caller).
        """
        q = abs(flow_m3ps)
        if dp_pa >= self.shutoff_pressure_pa:
            return self.max_voltage_v
        head = 1.0 if dp_pa <= 0.0 else 1.0 - self._droop * dp_pa
        v = q * self.nominal_voltage_v / (self.rated_flow_m3ps * head)
        if v < self.min_voltage_v:
            return self.min_voltage_v
        if v > self.max_voltage_v:
            return self.max_voltage_v
        return v

    def electrical_power_w(self, voltage_v: float, flow_m3ps: float, dp_pa: float) -> float:
        """P_el = V I_0 + Q max(dp, 0) / eta_h for a running pump; 0 when stalled/off."""
        if voltage_v < self.min_voltage_v:
            return 0.0
        v = voltage_v if voltage_v < self.max_voltage_v else self.max_voltage_v
        hydraulic_w = flow_m3ps * dp_pa if dp_pa > 0.0 else 0.0
        return v * self.no_load_current_a + hydraulic_w / self.hydraulic_efficiency

    def current_a(self, voltage_v: float, flow_m3ps: float, dp_pa: float) -> float:
        if voltage_v < self.min_voltage_v:
            return 0.0
        v = voltage_v if voltage_v < self.max_voltage_v else self.max_voltage_v
        return self.electrical_power_w(voltage_v, flow_m3ps, dp_pa) / v


def pump_model(profile: VehicleProfile, calibration: Calibration | None = None
               ) -> Pump | CalibratedPump:
    """The pump curve of ``profile``: the model ``Pump``, or the model scaled by the measured
    curve when ``calibration`` has one (>= 2 points; the file's heads and mass rates, the
    pump's 9-14 V range, the profile's surface density for mass <-> volume)."""
    pump = Pump(profile)
    if calibration is None or not calibration.has_pump_curve:
        return pump
    return CalibratedPump(pump, profile.pump.min_voltage_v, profile.pump.max_voltage_v,
                          calibration.pump_curve_voltage_v, calibration.pump_curve_flow_kgps,
                          calibration.pump_curve_head_pa, profile.surface_density_kgpm3)
