"""The Uno stage: what stands between the plant and the driver, as the plant node sees it.

One contract, two siblings:
- `vbs_sim.simulated_uno.SimulatedUno`: the firmware's behaviour in Python, for the driver's
  sim backend (commands on topics, telemetry published by the plant node);
- `vbs_drivers.hil_uno.HilUno`: the compiled firmware in simavr (vbs_uno.simavr), for
  hardware in the loop (commands and telemetry on the firmware's serial port).

Each plant frame the node calls `actuator_command` before every physics step (and ends a
step no later than `next_event_s`, when the Uno changes an output by itself: a pulse edge),
then `sample` once after the frame, then (if `publishes_telemetry`) `telemetry_fields`; pump
and valve commands from topics go to `command_pump` / `command_valves` (with the message's
`pulse_ms`). A stage has its first sensor reading before the first frame. No ROS in here.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod

from vbs_sim.plant import ActuatorCommand, Plant


class UnoStage(ABC):
    """The Uno between the plant and the driver: commands in, ActuatorCommand to the plant,
    sensor readings out.

    Besides the methods, a stage has (as attributes or properties):
    - ``publishes_telemetry`` (bool): the plant node publishes ``uno/telemetry`` from
      `telemetry_fields`; False when the driver gets the telemetry some other way;
    - ``failsafe_active`` (bool): the firmware's watchdog failsafe holds the actuators
      (pump off, fill closed, drain open); shown in the plant's diagnostics;
    - ``rejected_commands`` (int): commands refused so far, -1 when the stage cannot see it.
    """

    publishes_telemetry: bool
    failsafe_active: bool
    rejected_commands: int

    @abstractmethod
    def command_pump(self, direction: int, voltage_v: float, t_s: float,
                     pulse_ms: int = 0) -> bool:
        """A pump command (direction -1/0/+1, [V] mean voltage; pulse_ms > 0: a timed pump
        pulse) at plant time t_s [s]; False if refused (or not taken on this path)."""

    @abstractmethod
    def command_valves(self, fill_open: bool, drain_open: bool, t_s: float,
                       pulse_ms: int = 0) -> bool:
        """A valve command (pulse_ms > 0: a timed pulse of the one valve set open) at plant
        time t_s [s]; False if refused (or not taken)."""

    def command_drop_weight(self, t_s: float) -> bool:
        """Release the drop weight (ValveCommand.release_drop_weight) at plant time t_s [s];
        False if refused or not taken on this path (the HIL firmware gets it over serial)."""
        return False

    @property
    def autonomy_name(self) -> str:
        """What the firmware does on its own while `failsafe_active` (for diagnostics)."""
        return "failsafe"

    def next_event_s(self, t_s: float) -> float:
        """[s] the next time after t_s at which the stage changes an output by itself (the
        plant node ends its physics step there); inf: none known."""
        return float("inf")

    @abstractmethod
    def actuator_command(self, t_s: float) -> ActuatorCommand:
        """What the Uno's outputs make the plant's pump and valves do at t_s [s]."""

    @abstractmethod
    def sample(self, plant: Plant, dt_s: float) -> None:
        """Take the sensor readings of the frame that just ended (dt_s [s] long)."""

    @abstractmethod
    def telemetry_fields(self, plant: Plant) -> dict:
        """The fields of the frame's vbs_interfaces/UnoTelemetry (no header)."""


def advance_plant(plant: Plant, stage: UnoStage, t_s: float, dt_s: float,
                  max_step_s: float) -> None:
    """Step the plant from t_s [s] by dt_s [s] in equal steps of at most max_step_s, each
    split at the stage's `next_event_s` (so a 12 ms valve pulse lets 12 ms of flow through,
    not 10 or 20), with the stage's `actuator_command` for each piece."""
    n = max(1, math.ceil(dt_s / max_step_s - 1e-9))
    t = t_s
    for k in range(1, n + 1):
        step_end = t_s + dt_s * k / n
        while t < step_end - 1e-9:
            cmd = stage.actuator_command(t)
            t_next = min(step_end, stage.next_event_s(t))
            plant.step(t_next - t, cmd)
            t = t_next
