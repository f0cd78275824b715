"""The board's facts: the Arduino Uno R3 (ATmega328P) as the VBS wires it (paper Fig. 7).

Pins, the 10-bit ADC and its reference, the pump's PWM driver and its supply, the hardware
watchdog, and the arithmetic the firmware applies to them. The firmware gets every constant
through the generated `firmware/protocol_gen.h` (`vbs_uno.c_header`); the simulated Uno
(vbs_sim), the HIL stage and the driver (vbs_drivers) import them from here.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Pin:
    """An Uno pin: Arduino number and the ATmega328P port/bit behind it."""

    arduino: int
    port: str          # 'B', 'C' or 'D'
    bit: int
    role: str


PIN_PRESSURE = Pin(14, "C", 0, "A0: pressure transducer output (analogRead, eq. 8)")
PIN_FLOW = Pin(2, "D", 2, "hall flow sensor, INT0, falling edge, internal pull-up")
PIN_PUMP_PWM = Pin(5, "D", 5, "pump MOSFET driver gate, Timer0 OC0B fast PWM ~977 Hz")
PIN_PUMP_DIR = Pin(7, "D", 7, "pump routing/direction relay: HIGH = fill, LOW = drain")
PIN_FILL_VALVE = Pin(8, "B", 0, "fill (sea inlet) solenoid driver: HIGH = energised = open")
PIN_DRAIN_VALVE = Pin(9, "B", 1, "drain (outlet) solenoid driver: HIGH = energised = open")
PIN_STATUS_LED = Pin(13, "B", 5, "on-board LED: on while the failsafe holds")
PIN_DROP_WEIGHT = Pin(4, "D", 4, "drop-weight release driver (burn wire / latch solenoid "
                                 "MOSFET): HIGH = release; latched HIGH once released")
PINS = (PIN_PRESSURE, PIN_FLOW, PIN_PUMP_PWM, PIN_PUMP_DIR, PIN_FILL_VALVE, PIN_DRAIN_VALVE,
        PIN_STATUS_LED, PIN_DROP_WEIGHT)
PRESSURE_ADC_CHANNEL = 0            # A0

ADC_MAX_COUNT = 1023                # 10-bit analogRead (eq. 8)
ADC_REFERENCE_MV = 5000             # [mV] AVcc reference (eq. 9: V = 5/1023 * counts)
OVERSAMPLE = 16                     # analogRead samples averaged into one telemetry frame
PUMP_SUPPLY_MV = 14800              # [mV] battery feeding the PWM driver (4S Li-ion nominal)
PUMP_MV_MIN = 9000                  # [mV] pump voltage range of the paper (9-14 V)
PUMP_MV_MAX = 14000
PWM_TOP = 255                       # Timer0 8-bit fast PWM: duty = (OCR + 1) / 256
HW_WATCHDOG_MS = 500                # AVR hardware watchdog (firmware hang -> reset)
UNO_RX_BUFFER_BYTES = 64            # HardwareSerial receive ring buffer of the Uno
MCUSR_WDRF = 8                      # MCUSR reset-cause bit: the watchdog reset the MCU


# --- the firmware's arithmetic --------------------------------------------------------------
def _pwm_for_duty_steps(steps: int) -> int:
    """Compare value for a duty of `steps`/256: duty = (OCR + 1) / 256, clipped to Timer0."""
    return max(0, min(PWM_TOP, steps - 1))


def pump_pwm_for_mv(voltage_mv: int, supply_mv: int = PUMP_SUPPLY_MV) -> int:
    """Timer0 compare value the firmware writes for a pump voltage: average pin voltage
    duty * V_supply with duty = (OCR + 1) / 256 (fast PWM), rounded to the nearest step
    (the firmware's integer arithmetic, halves up)."""
    if voltage_mv <= 0:
        return 0
    return _pwm_for_duty_steps((voltage_mv * (PWM_TOP + 1) + supply_mv // 2) // supply_mv)


def pump_pwm_for_voltage(voltage_v: float, supply_v: float) -> int:
    """`pump_pwm_for_mv` for a voltage that is not a whole number of millivolts (the
    simulated Uno takes `pump/command` volts as they come): the nearest duty step. For whole
    millivolts at the board's supply it gives the firmware's value (no exact half step
    exists there; tests/test_plant_node.py checks every millivolt)."""
    if voltage_v <= 0.0:
        return 0
    return _pwm_for_duty_steps(round(voltage_v * (PWM_TOP + 1) / supply_v))


def pump_duty_for_pwm(pwm: int) -> float:
    """Duty on the pump pin for analogWrite(pwm) on Timer0 fast PWM (0 and 255 are the
    constant LOW/HIGH that the Arduino core writes)."""
    if pwm <= 0:
        return 0.0
    if pwm >= PWM_TOP:
        return 1.0
    return (pwm + 1) / (PWM_TOP + 1)


def pump_voltage_for_pwm(pwm: int, supply_mv: int = PUMP_SUPPLY_MV) -> float:
    """[V] average pump voltage for a compare value (PWM driver into the pump)."""
    return pump_duty_for_pwm(pwm) * supply_mv / 1000.0


def adc_counts_for_voltage(voltage_v: float) -> float:
    """Ideal counts for a sensor voltage, inverse of eq. 9 (V = 5/1023 * counts)."""
    return voltage_v * ADC_MAX_COUNT * 1000.0 / ADC_REFERENCE_MV
