"""The simulated Uno: what the Arduino Uno adds between the plant and the driver when the
driver's sim backend talks to the simulated plant: oversampled 10-bit pressure readings
(eq. 8), the flow-pulse counter, PWM quantisation of the pump voltage, command range checks
and the firmware's watchdog failsafe (pump off, fill closed, drain open when commands stop).

The board's numbers and PWM arithmetic are vbs_uno's (board: OVERSAMPLE, PUMP_SUPPLY_MV,
PUMP_MV_MIN/MAX, the PWM maths; protocol: WATCHDOG_MS_DEFAULT, the sample-count range).
No ROS in here: the plant node calls it (the `vbs_sim.uno_stage.UnoStage` contract).
"""
from __future__ import annotations

from dataclasses import dataclass

from vbs_uno.board import (
    OVERSAMPLE,
    PUMP_MV_MAX,
    PUMP_MV_MIN,
    PUMP_SUPPLY_MV,
    pump_duty_for_pwm,
    pump_pwm_for_voltage,
)
from vbs_uno.protocol import SAMPLE_COUNT_MAX, SAMPLE_COUNT_MIN, WATCHDOG_MS_DEFAULT

from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.uno_stage import UnoStage

MV_PER_V = 1000.0
MS_PER_S = 1000.0


@dataclass
class UnoConfig:
    oversample: int = OVERSAMPLE                        # analogRead samples per telemetry frame
    pump_supply_v: float = PUMP_SUPPLY_MV / MV_PER_V    # [V] battery behind the PWM pump driver
    watchdog_s: float = WATCHDOG_MS_DEFAULT / MS_PER_S  # [s] no valid command -> failsafe
    pump_min_v: float = PUMP_MV_MIN / MV_PER_V          # [V] pump voltage range accepted when on
    pump_max_v: float = PUMP_MV_MAX / MV_PER_V

    def __post_init__(self):
        if not SAMPLE_COUNT_MIN <= self.oversample <= SAMPLE_COUNT_MAX:
            raise ValueError(f"uno_oversample = {self.oversample}: allowed "
                             f"[{SAMPLE_COUNT_MIN}, {SAMPLE_COUNT_MAX}]")
        if not self.pump_max_v <= self.pump_supply_v:
            raise ValueError(f"uno_pump_supply_v = {self.pump_supply_v} V must be >= the pump's "
                             f"max {self.pump_max_v} V")
        if not self.watchdog_s > 0:
            raise ValueError(f"uno_watchdog_s = {self.watchdog_s}: must be > 0")


class SimulatedUno(UnoStage):
    """The Uno stage of the sim backend (its HIL sibling is vbs_drivers.hil_uno.HilUno):
    commands in, ActuatorCommand to the plant, telemetry fields out."""

    publishes_telemetry = True   # the plant node publishes uno/telemetry for the driver

    def __init__(self, config: UnoConfig):
        self.cfg = config
        self.direction = 0
        self.pwm = 0
        self.fill_open = False
        self.drain_open = False
        self.last_command_t_s = 0.0
        self.failsafe_active = False
        self.rejected_commands = 0
        self.seq = 0
        self.adc_mean = 0.0

    # --- commands ---------------------------------------------------------------------
    def command_pump(self, direction: int, voltage_v: float, t_s: float) -> bool:
        on = direction != 0 and voltage_v > 0.0
        if direction not in (-1, 0, 1) or (on and not
                                           self.cfg.pump_min_v <= voltage_v <= self.cfg.pump_max_v):
            self.rejected_commands += 1
            return False
        self.direction = direction if on else 0
        self.pwm = pump_pwm_for_voltage(voltage_v, self.cfg.pump_supply_v) if on else 0
        self._valid_command(t_s)
        return True

    def command_valves(self, fill_open: bool, drain_open: bool, t_s: float) -> bool:
        self.fill_open, self.drain_open = bool(fill_open), bool(drain_open)
        self._valid_command(t_s)
        return True

    def _valid_command(self, t_s: float):
        self.last_command_t_s = t_s
        self.failsafe_active = False

    # --- what reaches the plant --------------------------------------------------------
    def actuator_command(self, t_s: float) -> ActuatorCommand:
        if t_s - self.last_command_t_s > self.cfg.watchdog_s:
            self.failsafe_active = True
        if self.failsafe_active:   # the path that makes the vehicle rise, pump stopped
            self.direction, self.pwm, self.fill_open, self.drain_open = 0, 0, False, True
        return ActuatorCommand(pump_voltage_v=self.pump_voltage_v, pump_direction=self.direction,
                               fill_valve_open=self.fill_open, drain_valve_open=self.drain_open)

    @property
    def pump_voltage_v(self) -> float:
        """Mean voltage the PWM driver gives the pump."""
        if not self.direction:
            return 0.0
        return pump_duty_for_pwm(self.pwm) * self.cfg.pump_supply_v

    # --- what reaches the driver --------------------------------------------------------
    def sample(self, plant: Plant, _dt_s: float) -> None:
        """Take the frame's oversampled pressure reading (eq. 8)."""
        total = 0.0
        for _ in range(self.cfg.oversample):
            total += plant.sensor_adc_counts()
        self.adc_mean = total / self.cfg.oversample

    def telemetry_fields(self, plant: Plant) -> dict:
        self.seq += 1
        s = plant.state
        return dict(seq=self.seq, uno_time_ms=int(round(s.t_s * 1000.0)) & 0xFFFFFFFF,
                    pressure_adc=self.adc_mean, pressure_adc_samples=self.cfg.oversample,
                    flow_pulses=s.flow_pulses & 0xFFFFFFFF, pump_pwm=self.pwm,
                    pump_direction=self.direction, fill_valve_open=self.fill_open,
                    drain_valve_open=self.drain_open, failsafe_active=self.failsafe_active,
                    rejected_commands=self.rejected_commands)
