"""The Uno stage: what stands between the plant and the driver, as the plant node sees it.

One contract, two siblings:
- `vbs_sim.simulated_uno.SimulatedUno`: the firmware's behaviour in Python, for the driver's
  sim backend (commands on topics, telemetry published by the plant node);
- `vbs_drivers.hil_uno.HilUno`: the compiled firmware in simavr (vbs_uno.simavr), for
  hardware in the loop (commands and telemetry on the firmware's serial port).

Each plant frame the node calls `actuator_command` before every physics step, then `sample`
once after the frame, then (if `publishes_telemetry`) `telemetry_fields`; pump and valve
commands from topics go to `command_pump` / `command_valves`. No ROS in here.
"""
from __future__ import annotations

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
    def command_pump(self, direction: int, voltage_v: float, t_s: float) -> bool:
        """A pump command (direction -1/0/+1, [V] mean voltage) at plant time t_s [s];
        False if refused (or not taken on this path)."""

    @abstractmethod
    def command_valves(self, fill_open: bool, drain_open: bool, t_s: float) -> bool:
        """A valve command at plant time t_s [s]; False if refused (or not taken)."""

    @abstractmethod
    def actuator_command(self, t_s: float) -> ActuatorCommand:
        """What the Uno's outputs make the plant's pump and valves do at t_s [s]."""

    @abstractmethod
    def sample(self, plant: Plant, dt_s: float) -> None:
        """Take the sensor readings of the frame that just ended (dt_s [s] long)."""

    @abstractmethod
    def telemetry_fields(self, plant: Plant) -> dict:
        """The fields of the frame's vbs_interfaces/UnoTelemetry (no header)."""
