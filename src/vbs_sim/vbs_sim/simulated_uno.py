"""The simulated Uno: the firmware's twin (vbs_uno.firmware_model.FirmwareModel) between the
plant and the driver's sim backend. The same decisions as the compiled firmware
(tests/test_firmware_conformance.py holds them equal): command range checks and NAK
REFUSED, PWM quantisation of the pump voltage, timed valve and pump pulses to the
millisecond, the signed net flow count, the depth guard on its own oversampled A0 reading
(eq. 8, single conversions of the plant's transducer, noise included), the link-loss drain
with the pump to the surface, GUARD_DRAIN and SAFE_HOLD, the drop-weight release (the host's D
and the firmware's own; the plant applies it through ActuatorCommand.release_drop_weight).

Time: the plant's seconds, on the twin's millisecond clock. The plant node splits its physics
steps at `next_event_s` (a pulse edge, a drain starting, a guard reading) so that a 12 ms
valve pulse lets 12 ms of flow through. The guard levels come from the vehicle profile
(vbs_sim.uno_guard.guard_config), as the firmware built for that vehicle has them.
No ROS in here: the plant node calls it (the `vbs_sim.uno_stage.UnoStage` contract).
"""
from __future__ import annotations

from dataclasses import dataclass

from vbs_uno.board import OVERSAMPLE, PUMP_MV_MAX, PUMP_SUPPLY_MV, pump_duty_for_pwm
from vbs_uno.firmware_model import FirmwareModel
from vbs_uno.frames import (
    Ack,
    DropWeightRelease,
    Nak,
    PumpPulse,
    SetPump,
    SetValves,
    Telemetry,
    ValvePulse,
)
from vbs_uno.guard import GuardConfig
from vbs_uno.protocol import SAMPLE_COUNT_MAX, SAMPLE_COUNT_MIN, SEQ_MAX, WATCHDOG_MS_DEFAULT

from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.sensors import voltage_to_adc_counts
from vbs_sim.uno_guard import guard_config
from vbs_sim.uno_stage import UnoStage

MV_PER_V = 1000.0
MS_PER_S = 1000.0


@dataclass
class UnoConfig:
    oversample: int = OVERSAMPLE                        # analogRead samples per telemetry frame
    pump_supply_v: float = PUMP_SUPPLY_MV / MV_PER_V    # [V] battery behind the PWM pump driver
    watchdog_s: float = WATCHDOG_MS_DEFAULT / MS_PER_S  # [s] no valid command -> link-loss drain
    guard: GuardConfig | None = None                    # None: the plant profile's

    def __post_init__(self):
        if not SAMPLE_COUNT_MIN <= self.oversample <= SAMPLE_COUNT_MAX:
            raise ValueError(f"uno_oversample = {self.oversample}: allowed "
                             f"[{SAMPLE_COUNT_MIN}, {SAMPLE_COUNT_MAX}]")
        if not self.pump_supply_v >= PUMP_MV_MAX / MV_PER_V:
            raise ValueError(f"uno_pump_supply_v = {self.pump_supply_v} V must be >= the "
                             f"firmware's top pump voltage {PUMP_MV_MAX / MV_PER_V:g} V")
        if not self.watchdog_s > 0:
            raise ValueError(f"uno_watchdog_s = {self.watchdog_s}: must be > 0")


def _ms(t_s: float) -> int:
    return int(round(t_s * MS_PER_S))


class SimulatedUno(UnoStage):
    """The Uno stage of the sim backend (its HIL sibling is vbs_drivers.hil_uno.HilUno):
    commands in, ActuatorCommand to the plant, telemetry fields out; the firmware's logic is
    the twin's (`model`). It boots when it first sees the plant (`attach`, or the first
    `sample` / `telemetry_fields`): its first reading comes before its first frame."""

    publishes_telemetry = True   # the plant node publishes uno/telemetry for the driver

    def __init__(self, config: UnoConfig, plant: Plant | None = None):
        self.cfg = config
        self.plant: Plant | None = None
        self.model: FirmwareModel | None = None
        self._seq = 0
        self._last_flow_pulses = 0
        self._frame: Telemetry | None = None
        self._pending: list = []           # commands before the boot
        if plant is not None:
            self.attach(plant)

    # --- boot -------------------------------------------------------------------------
    def attach(self, plant: Plant) -> None:
        """Boot the firmware on this plant (its first guard reading)."""
        if self.model is not None:
            return
        self.plant = plant
        guard = self.cfg.guard if self.cfg.guard is not None else guard_config(plant.profile)
        self.model = FirmwareModel(guard, adc=self._adc,
                                   supply_mv=int(round(self.cfg.pump_supply_v * MV_PER_V)),
                                   oversample=self.cfg.oversample,
                                   watchdog_ms=_ms(self.cfg.watchdog_s))
        self.model.boot(_ms(plant.state.t_s))
        self._last_flow_pulses = plant.state.flow_pulses
        for command, t_s in self._pending:
            self._command(command, t_s)
        self._pending.clear()

    def _adc(self, n: int) -> list[int]:
        """n single analogRead(A0) conversions of the transducer output (eq. 8)."""
        t = self.plant.transducer
        return [voltage_to_adc_counts(self.plant.sensor_voltage_v(), t.adc_vref_v, t.adc_bits)
                for _ in range(n)]

    # --- commands ---------------------------------------------------------------------
    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) % (SEQ_MAX + 1)
        return self._seq

    def _command(self, command, t_s: float) -> Ack | Nak | None:
        if self.model is None:
            self._pending.append((command, t_s))
            return None
        self._catch_up_flow(t_s)
        return self.model.handle(command, max(_ms(t_s), self.model.now_ms))

    def command_pump(self, direction: int, voltage_v: float, t_s: float,
                     pulse_ms: int = 0) -> bool:
        """PumpCommand: P (or U with pulse_ms > 0), as the serial backend sends it: the
        voltage in whole millivolts, 0 with direction 0."""
        mv = int(round(voltage_v * MV_PER_V)) if direction else 0
        if pulse_ms > 0:
            command = PumpPulse(self._next_seq(), direction, mv, int(pulse_ms))
        else:
            command = SetPump(self._next_seq(), direction, mv)
        return not isinstance(self._command(command, t_s), Nak)

    def command_valves(self, fill_open: bool, drain_open: bool, t_s: float,
                       pulse_ms: int = 0) -> bool:
        """ValveCommand: V (or O with pulse_ms > 0 for the one valve set open)."""
        if pulse_ms > 0:
            direction = (1 if fill_open else 0) - (1 if drain_open else 0)
            command = ValvePulse(self._next_seq(), direction, int(pulse_ms))
        else:
            command = SetValves(self._next_seq(), bool(fill_open), bool(drain_open))
        return not isinstance(self._command(command, t_s), Nak)

    def command_drop_weight(self, t_s: float) -> bool:
        """ValveCommand.release_drop_weight: D (the Uno latches it; a repeat changes nothing)."""
        return not isinstance(self._command(DropWeightRelease(self._next_seq()), t_s), Nak)

    # --- what reaches the plant --------------------------------------------------------
    def _catch_up_flow(self, t_s: float) -> None:
        """The hall pulses of the step that just ended, signed by the outputs it ran with."""
        if self.plant is None:
            return
        pulses = self.plant.state.flow_pulses
        if pulses != self._last_flow_pulses:
            self.model.flow(pulses - self._last_flow_pulses, max(_ms(t_s), self.model.now_ms))
            self._last_flow_pulses = pulses

    def next_event_s(self, t_s: float) -> float:
        if self.model is None:
            return float("inf")
        return max(self.model.next_event_ms(), _ms(t_s) + 1) / MS_PER_S

    def actuator_command(self, t_s: float) -> ActuatorCommand:
        if self.model is None:
            return ActuatorCommand()
        self._catch_up_flow(t_s)
        self.model.advance(max(_ms(t_s), self.model.now_ms))
        out = self.model.outputs
        voltage = pump_duty_for_pwm(out.pump_pwm) * self.cfg.pump_supply_v \
            if out.pump_direction else 0.0
        return ActuatorCommand(pump_voltage_v=voltage, pump_direction=out.pump_direction,
                               fill_valve_open=out.fill_open, drain_valve_open=out.drain_open,
                               release_drop_weight=out.drop_weight_released)

    @property
    def failsafe_active(self) -> bool:
        return self.model is not None and self.model.failsafe_active

    @property
    def rejected_commands(self) -> int:
        return self.model.rejected_commands if self.model is not None else 0

    @property
    def autonomy_state(self) -> int:
        return int(self.model.autonomy) if self.model is not None else 0

    @property
    def autonomy_name(self) -> str:
        return self.model.autonomy.name if self.model is not None else "not booted"

    @property
    def guard_level(self) -> int:
        return int(self.model.guard_level) if self.model is not None else 0

    # --- what reaches the driver --------------------------------------------------------
    def sample(self, plant: Plant, _dt_s: float) -> None:
        """The frame's telemetry: a fresh oversampled reading (which the guard sees too)."""
        self.attach(plant)
        t_s = plant.state.t_s
        self._catch_up_flow(t_s)
        self._frame = self.model.telemetry(max(_ms(t_s), self.model.now_ms))

    def telemetry_fields(self, plant: Plant) -> dict:
        if self._frame is None:               # no frame sampled yet: sample now, never 0
            self.sample(plant, 0.0)
        t, self._frame = self._frame, None
        return dict(seq=t.seq, uno_time_ms=t.uno_time_ms, pressure_adc=t.pressure_adc,
                    pressure_adc_samples=t.pressure_adc_samples, flow_pulses=t.flow_pulses,
                    pump_pwm=t.pump_pwm, pump_direction=t.pump_direction,
                    fill_valve_open=t.fill_valve_open, drain_valve_open=t.drain_valve_open,
                    failsafe_active=t.failsafe_active, rejected_commands=t.rejected_commands,
                    autonomy_state=t.autonomy, guard_level=t.guard, pulse_state=t.pulse,
                    net_flow_pulses=t.net_flow_pulses, drop_weight_state=t.drop_weight)
