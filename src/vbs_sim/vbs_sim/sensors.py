"""Sensor models: the pressure transducer chain of eq. 8-11 and the hall flow sensor.

Pressure chain (paper section 4.1):
    transducer   V_sensor = V_offset + P_gauge[MPa] / 0.4            (inverse of eq. 10)
    ADC          V_s = analogRead(A0), 10 bit, 5 V reference          (eq. 8)
    host         V_sensor = 5/1023 * V_s                               (eq. 9)
                 P = (V_sensor - V_offset) * 0.4   [MPa, gauge]        (eq. 10)
                 H_op = P / (rho_f g)                                  (eq. 11)
Quantisation: one count is 5/1023 V * 0.4 MPa/V = 1955 Pa = 0.194 m of sea water
(``depth_per_count_m``). The ADC model is the ATmega328P's (datasheet: ADC = floor(V 1024 /
V_ref), clipped to 1023), so eq. 9's 1023 denominator is a 0.1 % scale mismatch the host
inherits (the report quantifies it); with ``oversample`` > 1 the mean of several noisy
readings is returned (noise dithers the quantiser: sub-count resolution).

Flow sensor: a hall-effect turbine gives ``pulses_per_litre`` pulses per litre in either
direction (it cannot tell direction: the driver knows it from the valve/pump state).
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass

from vbs_sim.profile import VehicleProfile
from vbs_sim.profile_schema import AdcParams, FlowSensorParams, TransducerParams

PA_PER_MPA = 1.0e6
M3_PER_LITRE = 1.0e-3
LPM_PER_M3PS = 60_000.0


# ---- eq. 8-11 as plain functions (shared by the driver and the firmware tests)
def adc_to_voltage(counts: float, vref_v: float = 5.0, counts_max: int = 1023) -> float:
    """Eq. 9: V_sensor = (5 / 1023) V_s."""
    return vref_v / counts_max * counts


def voltage_to_pressure_pa(v_sensor_v: float, v_offset_v: float,
                           slope_mpa_per_v: float = 0.4) -> float:
    """Eq. 10: P = (V_sensor - V_offset) * 0.4 MPa/V, returned as GAUGE pressure [Pa]."""
    return (v_sensor_v - v_offset_v) * slope_mpa_per_v * PA_PER_MPA


def pressure_to_depth_m(p_gauge_pa: float, density_kgpm3: float = 1025.0,
                        gravity_mps2: float = 9.81) -> float:
    """Eq. 11: H_op = P / (rho_f g) [m] from gauge pressure [Pa]."""
    return p_gauge_pa / (density_kgpm3 * gravity_mps2)


def pressure_to_voltage_v(p_gauge_pa: float, v_offset_v: float,
                          slope_mpa_per_v: float = 0.4) -> float:
    """Inverse of eq. 10: the ideal transducer output for a gauge pressure."""
    return v_offset_v + p_gauge_pa / PA_PER_MPA / slope_mpa_per_v


def voltage_to_adc_counts(v_in_v: float, vref_v: float = 5.0, bits: int = 10) -> int:
    """ATmega328P single conversion: floor(V_in 2^bits / V_ref), clipped to [0, 2^bits - 1]."""
    full = 1 << bits
    c = int(math.floor(v_in_v * full / vref_v))
    if c < 0:
        return 0
    return full - 1 if c >= full else c


def depth_per_count_m(vref_v: float = 5.0, counts_max: int = 1023,
                      slope_mpa_per_v: float = 0.4, density_kgpm3: float = 1025.0,
                      gravity_mps2: float = 9.81) -> float:
    """Depth resolution of one ADC count through eq. 9-11 [m] (0.194 m for the paper)."""
    return pressure_to_depth_m(voltage_to_pressure_pa(adc_to_voltage(1.0, vref_v, counts_max),
                                                      0.0, slope_mpa_per_v),
                               density_kgpm3, gravity_mps2)


# ---- models with state / noise
@dataclass
class PressureTransducer:
    """Gauge transducer (vented to the atmospheric reference) + the Uno's ADC."""
    slope_mpa_per_v: float
    offset_v: float
    noise_std_v: float
    supply_v: float
    atmospheric_pressure_pa: float
    adc_bits: int = 10
    adc_vref_v: float = 5.0
    eq9_counts_max: int = 1023
    oversample: int = 1

    @classmethod
    def from_profile(cls, profile: VehicleProfile) -> PressureTransducer:
        t: TransducerParams = profile.sensor.transducer
        a: AdcParams = profile.sensor.adc
        return cls(slope_mpa_per_v=t.slope_mpa_per_v, offset_v=t.offset_v,
                   noise_std_v=t.noise_std_v, supply_v=t.supply_v,
                   atmospheric_pressure_pa=profile.sea.atmospheric_pressure_pa,
                   adc_bits=a.bits, adc_vref_v=a.vref_v, eq9_counts_max=a.eq9_counts_max,
                   oversample=a.oversample)

    def ideal_voltage_v(self, p_abs_pa: float) -> float:
        """Noise-free output, clipped to [0, supply] [V]."""
        v = pressure_to_voltage_v(p_abs_pa - self.atmospheric_pressure_pa, self.offset_v,
                                  self.slope_mpa_per_v)
        return min(max(v, 0.0), self.supply_v)

    def voltage_v(self, p_abs_pa: float, rng: random.Random | None = None) -> float:
        """Output with white noise (std ``noise_std_v``) if an rng is given [V]."""
        v = pressure_to_voltage_v(p_abs_pa - self.atmospheric_pressure_pa, self.offset_v,
                                  self.slope_mpa_per_v)
        if rng is not None and self.noise_std_v > 0.0:
            v += rng.gauss(0.0, self.noise_std_v)
        return min(max(v, 0.0), self.supply_v)

    def adc_counts(self, p_abs_pa: float, rng: random.Random | None = None) -> float:
        """analogRead (eq. 8) averaged over ``oversample`` conversions (float if > 1)."""
        if self.oversample == 1:
            return voltage_to_adc_counts(self.voltage_v(p_abs_pa, rng), self.adc_vref_v,
                                         self.adc_bits)
        total = 0
        for _ in range(self.oversample):
            total += voltage_to_adc_counts(self.voltage_v(p_abs_pa, rng), self.adc_vref_v,
                                           self.adc_bits)
        return total / self.oversample

    def counts_to_gauge_pa(self, counts: float) -> float:
        """Host side, eq. 9-10."""
        return voltage_to_pressure_pa(adc_to_voltage(counts, self.adc_vref_v,
                                                     self.eq9_counts_max),
                                      self.offset_v, self.slope_mpa_per_v)

    def counts_to_depth_m(self, counts: float, density_kgpm3: float,
                          gravity_mps2: float) -> float:
        """Host side, eq. 9-11."""
        return pressure_to_depth_m(self.counts_to_gauge_pa(counts), density_kgpm3, gravity_mps2)

    def depth_per_count_m(self, density_kgpm3: float, gravity_mps2: float) -> float:
        return depth_per_count_m(self.adc_vref_v, self.eq9_counts_max, self.slope_mpa_per_v,
                                 density_kgpm3, gravity_mps2)


class FlowSensor:
    """Hall turbine: cumulative pulse count from the volume that passed (either direction)."""

    __slots__ = ("pulses_per_m3", "min_flow_m3ps", "_fraction", "pulses")

    def __init__(self, pulses_per_litre: float, min_flow_lpm: float = 0.0):
        self.pulses_per_m3 = pulses_per_litre / M3_PER_LITRE
        self.min_flow_m3ps = min_flow_lpm / LPM_PER_M3PS
        self._fraction = 0.0
        self.pulses = 0

    @classmethod
    def from_profile(cls, profile: VehicleProfile) -> FlowSensor:
        f: FlowSensorParams = profile.sensor.flow
        return cls(f.pulses_per_litre, f.min_flow_lpm)

    def update(self, volume_m3: float, dt_s: float) -> int:
        """Add the volume that passed in dt (sign ignored); returns the cumulative count."""
        v = abs(volume_m3)
        if dt_s > 0.0 and v / dt_s < self.min_flow_m3ps:
            return self.pulses                   # rotor stalled below its threshold flow
        self._fraction += v * self.pulses_per_m3
        whole = int(self._fraction)
        if whole:
            self.pulses += whole
            self._fraction -= whole
        return self.pulses

    def volume_m3(self, pulses: int) -> float:
        """Volume represented by a pulse count [m^3]."""
        return pulses / self.pulses_per_m3
