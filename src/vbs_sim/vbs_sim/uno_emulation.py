"""What the Arduino Uno adds between the plant and the driver when the driver's sim backend
talks to the simulated plant: oversampled 10-bit pressure readings (eq. 8), the flow-pulse
counter, PWM quantisation of the pump voltage, command range checks and the firmware's
watchdog failsafe (pump off, fill closed, drain open when commands stop).

The numbers mirror the firmware (vbs_drivers/protocol.py: OVERSAMPLE, PUMP_SUPPLY_MV,
WATCHDOG_MS_DEFAULT, PUMP_MV_MIN/MAX); tests/test_plant_node.py checks that they agree.
No ROS in here: the plant node calls it.
"""
from __future__ import annotations

from dataclasses import dataclass

from vbs_sim.plant import ActuatorCommand, Plant

PWM_TOP = 255   # Timer0 8-bit fast PWM: duty = (OCR + 1) / 256; 0 and 255 are constant


def pwm_for_voltage(voltage_v: float, supply_v: float) -> int:
    """Compare value the firmware writes for a pump voltage (nearest 1/256 duty step)."""
    if voltage_v <= 0.0:
        return 0
    steps = round(voltage_v * (PWM_TOP + 1) / supply_v)
    return max(0, min(PWM_TOP, steps - 1))


def voltage_for_pwm(pwm: int, supply_v: float) -> float:
    """[V] mean voltage the PWM driver gives the pump for a compare value."""
    if pwm <= 0:
        return 0.0
    return supply_v if pwm >= PWM_TOP else supply_v * (pwm + 1) / (PWM_TOP + 1)


@dataclass
class UnoConfig:
    oversample: int = 16           # analogRead samples averaged per telemetry frame
    pump_supply_v: float = 14.8    # [V] battery behind the PWM pump driver
    watchdog_s: float = 2.0        # [s] no valid command for this long -> failsafe
    pump_min_v: float = 9.0        # [V] pump voltage range accepted when on
    pump_max_v: float = 14.0

    def __post_init__(self):
        if not 1 <= self.oversample <= 64:
            raise ValueError(f"uno_oversample = {self.oversample}: allowed [1, 64]")
        if not self.pump_max_v <= self.pump_supply_v:
            raise ValueError(f"uno_pump_supply_v = {self.pump_supply_v} V must be >= the pump's "
                             f"max {self.pump_max_v} V")
        if not self.watchdog_s > 0:
            raise ValueError(f"uno_watchdog_s = {self.watchdog_s}: must be > 0")


class UnoEmulation:
    """The Uno as the plant node sees it (the HIL variant in vbs_drivers has the same
    methods): commands in, ActuatorCommand to the plant, telemetry fields out."""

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
        self.pwm = pwm_for_voltage(voltage_v, self.cfg.pump_supply_v) if on else 0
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
        return voltage_for_pwm(self.pwm, self.cfg.pump_supply_v) if self.direction else 0.0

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
