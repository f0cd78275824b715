"""Raw Uno telemetry -> engineering units: absolute pressure, depth, tank water mass.

The same code runs for the sim backend (the plant publishes Uno-style raw telemetry) and the
serial backend (the real firmware), so the controller sees identical topics either way.

Pressure chain (paper eq. 8-11), via vbs_sim.sensors:
  counts (mean of N analogRead samples, eq. 8) -> V (see below)
  -> P_gauge = (V - V_offset) * 0.4 MPa/V (eq. 10) -> P_abs = P_gauge + P_atm
  -> depth H = P_gauge / (rho g) (eq. 11).
ADC conversion (issue 11). The ATmega328P converts floor(V 2^10 / V_ref) (datasheet; the
model of vbs_sim.sensors.voltage_to_adc_counts), so a reading stands for the code bin
[c, c + 1) and its best voltage is the bin centre, V = (c + 0.5) V_ref / 2^10
(``CONVERSION_BIN_CENTRE``, the default). For the mean of N conversions that the noise
dithers (noise >= about 0.4 count, as the transducer's 2 mV), E[mean] = V 2^10 / V_ref - 1/2,
so the same formula is unbiased for the mean too. The paper's eq. 9, V = (5/1023) c
(``CONVERSION_EQ9``), reads 0.5 count (0.097 m) shallow plus a 0.1 % scale error (+0.06 m at
60 m): the ~0.05-0.07 m shallow readings seen at the surface and at 10 m. The pressure-zero
calibration measures V_offset through the same conversion, so what it stores is the
transducer's true zero voltage, consistent with the conversion in use.
Variance: per sample, quantisation (1 count^2 / 12) plus transducer noise sigma. What the
noise leaves of the quantiser's sawtooth is a bias at each level, B = sum_k q^2 / (2 pi^2 k^2)
exp(-4 pi^2 k^2 sigma^2 / q^2) (its Fourier series, each harmonic damped by the Gaussian's
characteristic function: Widrow's quantisation theorem), which an average keeps; the rest
scatters from conversion to conversion and the mean of N divides it by N:
var = (q^2 / 12 + sigma^2 - B) / N + B (no noise: B = q^2 / 12, an undithered average does
not beat the step); plus the variance of the calibrated V_offset. About 0.19 m of sea water
per count (eq. 9-11): at the profile's 2 mV (0.41 count) B is 0.1 % of q^2 / 12 and the 16x
mean's 1 sigma is 0.024 m (the sim Uno's and the HIL harness's readings scatter by 0.024-
0.027 m).

Tank water from the hall flow sensor: pulses are unsigned, so their direction comes from the
pump direction in the same frame (the actuator state the interval ran under), else from the
passive forward flow through an open path (fill path: in when sea > tank air; drain path:
out when tank air > sea; the pumps' check valves block reverse flow);
mass = pulses / (pulses per litre) * 1e-3 m^3/L * rho. Each pulse adds variance
(sigma_fraction * pulse mass)^2, so the uncertainty grows with the water moved.
Tank air pressure from the estimate by Boyle's law (eq. 4, polytropic option), with the
relief valve venting air when it exceeds sea pressure + cracking pressure (vbs_sim.tank).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from vbs_sim.calibration import Calibration
from vbs_sim.profile import VehicleProfile
from vbs_sim.tank import BallastTank

from vbs_drivers.limits import DriverLimits
from vbs_sim import sensors

U32_MODULUS = 2 ** 32      # flow_pulses is the firmware's uint32 counter
I32_MODULUS = 2 ** 32      # net_flow_pulses is the firmware's int32 counter
CONVERSION_BIN_CENTRE = "bin_centre"   # V = (c + 0.5) V_ref / 2^bits (unbiased, issue 11)
CONVERSION_EQ9 = "eq9"                 # V = V_ref / 1023 c (the paper's eq. 9)
CONVERSIONS = (CONVERSION_BIN_CENTRE, CONVERSION_EQ9)
INITIAL_AT_UNO_BOOT = "uno_boot"       # initial water = the tank when the Uno's counts began
INITIAL_AT_DRIVER_START = "driver_start"   # initial water = the tank at the first frame
# [ms] pulses the Uno counts with both paths closed this soon after its last signed ones
# belong to that flow (FlowIntegrator: the rotor's run-on; HIL's pulses come a frame late)
FLOW_TAIL_MS = 250


@dataclass(frozen=True)
class RawTelemetry:
    """One UnoTelemetry frame, ROS-free (same fields, same meaning)."""

    stamp_s: float             # [s] header stamp (sim or wall time)
    seq: int
    uno_time_ms: int
    pressure_adc: float        # [counts] mean of the oversampled analogRead(A0)
    pressure_adc_samples: int
    flow_pulses: int           # cumulative, both directions
    pump_pwm: int
    pump_direction: int
    fill_valve_open: bool
    drain_valve_open: bool
    failsafe_active: bool
    rejected_commands: int
    stamp_ns: int | None = None  # exact header stamp [ns] (a float of wall-time seconds
                                 # cannot hold nanoseconds); None: from stamp_s
    # protocol 2: what the firmware does on its own (UnoTelemetry.AUTONOMY_*, GUARD_*,
    # PULSE_*) and its signed pulse count (+ fill path / pump filling, - drain path / pump
    # draining, since boot); defaults for frames without them
    autonomy_state: int = 0
    guard_level: int = 0
    pulse_state: int = 0
    net_flow_pulses: int = 0
    drop_weight_state: int = 0   # protocol 3: UnoTelemetry.DROP_WEIGHT_* (0 attached)

    @property
    def exact_stamp_ns(self) -> int:
        return self.stamp_ns if self.stamp_ns is not None else int(round(self.stamp_s * 1e9))


@dataclass(frozen=True)
class SensorModel:
    """Constants of the conversion (profile values, V_offset and K-factor from calibration)."""

    vref_v: float                  # [V] ADC reference (eq. 9)
    counts_max: int                # eq. 9 denominator (paper: 1023)
    slope_mpa_per_v: float         # eq. 10 slope (paper: 0.4 MPa/V)
    offset_v: float                # eq. 10 V_offset (calibrated)
    offset_variance_v2: float      # [V^2] variance of the calibrated V_offset
    noise_std_v: float             # [V] transducer output noise (1 sigma)
    atmospheric_pressure_pa: float
    water_density_kgpm3: float
    gravity_mps2: float
    pulses_per_litre: float        # flow sensor K-factor (calibrated)
    tank: BallastTank              # air cushion relations (eq. 4) and relief valve
    tank_empty_water_mass_kg: float
    tank_full_water_mass_kg: float
    adc_bits: int = 10             # ATmega328P: 10-bit conversions
    conversion: str = CONVERSION_BIN_CENTRE

    def __post_init__(self) -> None:
        if self.conversion not in CONVERSIONS:
            raise ValueError(f"adc_conversion = {self.conversion!r}: allowed {CONVERSIONS}")

    @property
    def volts_per_count(self) -> float:
        if self.conversion == CONVERSION_EQ9:
            return sensors.adc_to_voltage(1.0, self.vref_v, self.counts_max)  # eq. 9
        return self.vref_v / (1 << self.adc_bits)

    def counts_to_voltage(self, counts: float) -> float:
        """[V] the transducer output a (mean) reading stands for (see the module doc)."""
        if self.conversion == CONVERSION_EQ9:
            return sensors.adc_to_voltage(counts, self.vref_v, self.counts_max)   # eq. 9
        return (counts + 0.5) * self.vref_v / (1 << self.adc_bits)

    def counts_at_depth(self, depth_m: float) -> float:
        """The mean reading the conversion turns into ``depth_m`` [counts] (its inverse)."""
        gauge = depth_m * self.water_density_kgpm3 * self.gravity_mps2
        v = sensors.pressure_to_voltage_v(gauge, self.offset_v, self.slope_mpa_per_v)
        if self.conversion == CONVERSION_EQ9:
            return v * self.counts_max / self.vref_v
        return v * (1 << self.adc_bits) / self.vref_v - 0.5

    def reading_in_range(self, pressure_adc: float, samples: int, max_depth_m: float,
                         margin_m: float) -> bool:
        """A reading the transducer can give: at least one sample, not saturated, between
        ``margin_m`` above its zero and ``max_depth_m + margin_m``."""
        top = (1 << self.adc_bits) - 1
        return (samples > 0 and math.isfinite(pressure_adc) and 0.0 < pressure_adc < top
                and self.counts_at_depth(-margin_m) <= pressure_adc
                <= self.counts_at_depth(max_depth_m + margin_m))

    @property
    def pulse_mass_kg(self) -> float:
        return sensors.M3_PER_LITRE / self.pulses_per_litre * self.water_density_kgpm3


def sensor_model(profile: VehicleProfile, limits: DriverLimits, calibration: Calibration,
                 conversion: str = CONVERSION_BIN_CENTRE) -> SensorModel:
    """The conversion constants: the profile's, with V_offset and K from the calibration."""
    t, a = profile.sensor.transducer, profile.sensor.adc
    offset = calibration.pressure_offset_v
    offset_var = calibration.pressure_offset_variance_v2
    ppl = calibration.pulses_per_litre
    return SensorModel(
        vref_v=a.vref_v, counts_max=a.eq9_counts_max, slope_mpa_per_v=t.slope_mpa_per_v,
        offset_v=t.offset_v if offset is None else offset,
        offset_variance_v2=0.0 if offset_var is None else offset_var,
        noise_std_v=t.noise_std_v,
        atmospheric_pressure_pa=limits.atmospheric_pressure_pa,
        water_density_kgpm3=limits.water_density_kgpm3, gravity_mps2=limits.gravity_mps2,
        pulses_per_litre=profile.sensor.flow.pulses_per_litre if ppl is None else ppl,
        tank=BallastTank.from_params(profile.tank),
        tank_empty_water_mass_kg=limits.tank_empty_water_mass_kg,
        tank_full_water_mass_kg=limits.tank_full_water_mass_kg,
        adc_bits=a.bits, conversion=conversion)


@dataclass(frozen=True)
class PressureEstimate:
    sensor_voltage_v: float    # [V] eq. 9
    gauge_pa: float            # [Pa] eq. 10
    absolute_pa: float         # [Pa] gauge + atmospheric
    variance_pa2: float        # [Pa^2]
    depth_m: float             # [m] eq. 11, + down
    depth_variance_m2: float   # [m^2]


@dataclass(frozen=True)
class TankEstimate:
    water_mass_kg: float
    water_mass_variance_kg2: float
    water_volume_m3: float
    fill_fraction: float
    inner_volume_m3: float
    air_pressure_pa: float     # [Pa] absolute, eq. 4
    at_empty_limit: bool
    at_full_limit: bool
    flow_direction: int        # direction attributed to the last interval's pulses
    relief_valve_open: bool    # the estimated cushion pressure reached the relief limit


@functools.lru_cache(maxsize=8)
def quantiser_bias_variance(q: float, noise_var: float, harmonics: int = 40) -> float:
    """B: the variance over levels of the bias a quantiser of step q keeps under Gaussian
    noise of variance ``noise_var`` (module doc; q^2 / 12 without noise) [q's unit^2]: the
    first ``harmonics`` terms, the rest at most the last one's damping times the sum of
    1/k^2 over k > K, ~1 / (K + 1/2))."""
    damp = [math.exp(-4.0 * math.pi ** 2 * k * k * noise_var / (q * q))
            for k in range(1, harmonics + 1)]
    series = (sum(d / (k * k) for k, d in enumerate(damp, start=1))
              + damp[-1] / (harmonics + 0.5))
    return q * q / (2.0 * math.pi ** 2) * series


def convert_pressure(model: SensorModel, pressure_adc: float, samples: int) -> PressureEstimate:
    """Eq. 8-11 with the variance of the result (see the module doc)."""
    v = model.counts_to_voltage(pressure_adc)          # eq. 9 / bin centre (module doc)
    gauge = sensors.voltage_to_pressure_pa(v, model.offset_v, model.slope_mpa_per_v)  # eq. 10
    n = max(1, int(samples))
    q = model.volts_per_count
    quant_var = q * q / 12.0
    noise_var = model.noise_std_v ** 2
    bias_var = quantiser_bias_variance(q, noise_var)               # module doc
    sample_var = (quant_var + noise_var - bias_var) / n + bias_var
    slope_pa_per_v = model.slope_mpa_per_v * 1.0e6
    var_pa = slope_pa_per_v ** 2 * (sample_var + model.offset_variance_v2)
    rho_g = model.water_density_kgpm3 * model.gravity_mps2
    depth = sensors.pressure_to_depth_m(gauge, model.water_density_kgpm3,
                                        model.gravity_mps2)                          # eq. 11
    return PressureEstimate(v, gauge, gauge + model.atmospheric_pressure_pa, var_pa,
                            depth, var_pa / rho_g ** 2)


class FlowIntegrator:
    """Tank water mass from the flow count, with a variance that grows per pulse.

    Protocol 2 Unos sign every pulse themselves (``net_flow_pulses``: + while the fill path
    is open or the pump fills, - while the drain path is open or the pump drains, since
    boot): once a frame has shown a non-zero signed count, each frame's change of it is the
    water moved. Pulses with both paths closed (the Uno gives them no sign) within
    FLOW_TAIL_MS of the last signed ones are that flow's tail (a rotor runs on for a moment
    after its valve shuts; in HIL the plant's pulses reach the Uno a frame late, and a 60 ms
    step's all came after its valve closed: the count lost 60 g over the demo's holds) and
    count with its sign; later ones add uncertainty only. Before that (a protocol 1 Uno, a replayed old bag) the unsigned pulses
    take the direction of the frame's actuator state as before.

    Recovery (``initial_at = "uno_boot"``, the default): ``initial_water_mass_kg`` is the tank
    when the Uno's counts began (its boot), so the first frame sets the estimate to
    initial + net_flow_pulses x pulse mass: a driver that respawns while the Uno kept
    running finds the water the Uno moved meanwhile (its own link-loss drain too). With
    ``"driver_start"`` the initial value is the tank at the driver's first frame.
    """

    def __init__(self, model: SensorModel, initial_water_mass_kg: float,
                 initial_variance_kg2: float, pulse_sigma_fraction: float,
                 initial_at: str = INITIAL_AT_UNO_BOOT):
        if not math.isfinite(initial_water_mass_kg) or initial_water_mass_kg < 0.0:
            raise ValueError(f"initial_water_mass_kg must be >= 0 kg, got {initial_water_mass_kg}")
        if initial_at not in (INITIAL_AT_UNO_BOOT, INITIAL_AT_DRIVER_START):
            raise ValueError(f"initial_water_at = {initial_at!r}: allowed "
                             f"{INITIAL_AT_UNO_BOOT}, {INITIAL_AT_DRIVER_START}")
        self.model = model
        self.water_mass_kg = float(initial_water_mass_kg)
        self.variance_kg2 = float(initial_variance_kg2)
        self.pulse_sigma_fraction = pulse_sigma_fraction
        self.initial_at = initial_at
        self.air_content = model.tank.sealed_air_content  # K = p V_air^n (eq. 4)
        self._last_pulses: int | None = None
        self._last_net: int | None = None
        self._last_uno_ms: int | None = None
        self._last_direction = 0
        self._last_signed: tuple[int, int] | None = None   # (sign, uno ms) of the last
        self.tail_pulses = 0           # unsigned pulses counted as a flow's tail
        self.signed = False            # the Uno signs its pulses (protocol 2)
        self.counter_resets = 0        # firmware rebooted (counter went backwards)
        self.unattributed_pulses = 0   # pulses with no pump and no open valve to explain them
        self.recovered_kg = 0.0        # water the Uno had moved before the first frame
        self.last_pulses = 0           # pulses counted in the last frame
        self.last_moved_kg = 0.0       # signed water the last frame moved [kg]

    def reset(self, water_mass_kg: float, variance_kg2: float) -> None:
        self.water_mass_kg, self.variance_kg2 = float(water_mass_kg), float(variance_kg2)

    def continue_from(self, previous: FlowIntegrator) -> None:
        """Count on from where ``previous`` stopped (a converter rebuilt with a new sensor
        model after a calibration): its last counter values and the tank's air content
        (the next frame's pulses are the ones since its last frame)."""
        self._last_pulses, self._last_net = previous._last_pulses, previous._last_net
        self._last_uno_ms, self.signed = previous._last_uno_ms, previous.signed
        self._last_direction, self._last_signed = previous._last_direction, previous._last_signed
        self.air_content = previous.air_content

    @property
    def water_std_kg(self) -> float:
        """[kg] 1-sigma of the water estimate."""
        return math.sqrt(self.variance_kg2)

    def air_pressure_pa(self) -> float:
        """Eq. 4 for the estimated water volume and the estimated air content."""
        v_water = self.water_mass_kg / self.model.water_density_kgpm3
        return self.model.tank.air_pressure_pa(v_water, self.air_content)

    def _direction(self, frame: RawTelemetry, sea_pressure_pa: float) -> int:
        if frame.pump_direction in (1, -1):
            return frame.pump_direction
        # passive flow through an open path, forward only (the pumps' check valves)
        p_air = self.air_pressure_pa()
        if frame.fill_valve_open and sea_pressure_pa > p_air:
            return 1
        if frame.drain_valve_open and p_air > sea_pressure_pa:
            return -1
        return 0

    def _deltas(self, frame: RawTelemetry) -> tuple[int, int]:
        """(unsigned pulses, signed pulses) since the last frame; the first frame recovers
        what the Uno counted before it."""
        pulses, net = int(frame.flow_pulses), int(frame.net_flow_pulses)
        if net:
            self.signed = True
        if self._last_pulses is None:
            self._last_pulses, self._last_net = pulses, net
            self._last_uno_ms = frame.uno_time_ms
            return 0, (net if self.initial_at == INITIAL_AT_UNO_BOOT else 0)
        delta = (pulses - self._last_pulses) % U32_MODULUS
        dnet = (net - self._last_net + I32_MODULUS // 2) % I32_MODULUS - I32_MODULUS // 2
        rebooted = delta > U32_MODULUS // 2 or (
            self._last_uno_ms is not None and frame.uno_time_ms + 1000 < self._last_uno_ms)
        if rebooted:        # the board restarted: its counters began again at 0
            self.counter_resets += 1
            delta, dnet = pulses, net
        self._last_pulses, self._last_net = pulses, net
        self._last_uno_ms = frame.uno_time_ms
        return delta, dnet

    def update(self, frame: RawTelemetry, sea_pressure_pa: float) -> TankEstimate:
        m = self.model
        first = self._last_pulses is None
        delta, dnet = self._deltas(frame)
        before = self.water_mass_kg
        sigma2 = (self.pulse_sigma_fraction * m.pulse_mass_kg) ** 2
        if first and dnet:
            self.recovered_kg = dnet * m.pulse_mass_kg
            self.water_mass_kg += self.recovered_kg
            self.variance_kg2 += abs(dnet) * sigma2
        direction = self._direction(frame, sea_pressure_pa)
        if self.signed and not first:
            self.water_mass_kg += dnet * m.pulse_mass_kg
            self.variance_kg2 += abs(dnet) * sigma2
            unsigned = max(0, delta - abs(dnet))   # counted with both paths closed
            if dnet:
                direction = 1 if dnet > 0 else -1
                self._last_signed = (direction, frame.uno_time_ms)
            tail = self._last_signed is not None and \
                frame.uno_time_ms - self._last_signed[1] <= FLOW_TAIL_MS
            if unsigned and tail:                  # the last flow's tail (class doc)
                self.water_mass_kg += self._last_signed[0] * unsigned * m.pulse_mass_kg
                self.variance_kg2 += unsigned * sigma2
                self.tail_pulses += unsigned
            else:
                self.variance_kg2 += (unsigned * m.pulse_mass_kg) ** 2
        else:
            if direction == 0 and delta:
                direction = self._last_direction   # pump just stopped: pulses of the last run
                if direction == 0:
                    self.unattributed_pulses += delta
            if delta and direction:
                self.water_mass_kg += direction * delta * m.pulse_mass_kg
                self.variance_kg2 += delta * sigma2
            elif delta:  # unknown direction: count the pulses as uncertainty only
                self.variance_kg2 += (delta * m.pulse_mass_kg) ** 2
        if direction:
            self._last_direction = direction
        capacity = m.tank.max_water_volume_m3 * m.water_density_kgpm3
        self.water_mass_kg = min(max(self.water_mass_kg, 0.0), capacity)
        self.last_pulses = delta
        self.last_moved_kg = 0.0 if first else self.water_mass_kg - before
        volume = self.water_mass_kg / m.water_density_kgpm3
        self.air_content, vented = m.tank.vent(volume, self.air_content, sea_pressure_pa)
        return TankEstimate(
            water_mass_kg=self.water_mass_kg,
            water_mass_variance_kg2=self.variance_kg2,
            water_volume_m3=volume,
            fill_fraction=volume / m.tank.inner_volume_m3,
            inner_volume_m3=m.tank.inner_volume_m3,
            air_pressure_pa=self.air_pressure_pa(),
            at_empty_limit=self.water_mass_kg <= m.tank_empty_water_mass_kg,
            at_full_limit=self.water_mass_kg >= m.tank_full_water_mass_kg,
            flow_direction=direction,
            relief_valve_open=vented,
        )


class TelemetryConverter:
    """One frame in, pressure + depth + tank estimates out.

    ``in_range`` says whether the frame's reading is one the transducer can give
    (``SensorModel.reading_in_range`` with ``max_depth_m`` and ``margin_m``); for one that is
    not (no samples, the ADC saturated, the sim Uno's 0-count first frame before protocol
    2) the tank estimate uses the last in-range pressure and the caller should not publish
    the depth."""

    def __init__(self, model: SensorModel, flow: FlowIntegrator,
                 max_depth_m: float = math.inf, margin_m: float = 1.0):
        self.model = model
        self.flow = flow
        self.max_depth_m = max_depth_m
        self.margin_m = margin_m
        self.frames = 0
        self.last_seq: int | None = None
        self.dropped_frames = 0        # gaps in the telemetry sequence numbers
        self.in_range = True           # the last frame's reading
        self.last_valid: PressureEstimate | None = None

    def convert(self, frame: RawTelemetry) -> tuple[PressureEstimate, TankEstimate]:
        if self.last_seq is not None and frame.seq > self.last_seq + 1:
            self.dropped_frames += frame.seq - self.last_seq - 1
        self.last_seq = frame.seq
        self.frames += 1
        pressure = convert_pressure(self.model, frame.pressure_adc, frame.pressure_adc_samples)
        self.in_range = self.model.reading_in_range(
            frame.pressure_adc, frame.pressure_adc_samples, self.max_depth_m, self.margin_m)
        if self.in_range:
            self.last_valid = pressure
            sea_pa = pressure.absolute_pa
        else:
            sea_pa = (self.last_valid.absolute_pa if self.last_valid is not None
                      else self.model.atmospheric_pressure_pa)
        tank = self.flow.update(frame, sea_pa)
        return pressure, tank
