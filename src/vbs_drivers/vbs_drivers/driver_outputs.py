"""What DriverCore hands the node: stamped actuator commands, the applied state with its
estimates, and a telemetry frame's outputs. No ROS in here."""
from __future__ import annotations

import math
from dataclasses import dataclass

from vbs_sim.plant import ActuatorCommand

from vbs_drivers.backends.base import Pulse
from vbs_drivers.telemetry import PressureEstimate, TankEstimate


@dataclass(frozen=True)
class StampedCommand:
    command: ActuatorCommand
    stamp_ns: int
    limited_by: str
    pulse: Pulse | None = None   # a timed pulse to start with it (MODE_MASS_STEP), sent once


@dataclass(frozen=True)
class ActuatorEstimate:
    """What the driver applies now, with the pump's electrical estimate (profile model)."""

    command: ActuatorCommand
    pump_power_w: float        # [W] at the present head (vbs_sim.pump.pump_model)
    pump_energy_j: float       # [J] since the driver started (telemetry time)
    limited_by: str
    failsafe_active: bool
    rejected_commands: int
    pulse_active: bool = False
    last_step_id: int = 0          # 0 also before any step (ActuatorState is uint32)
    last_step_mass_kg: float = 0.0
    failsafe_reason: str = ""
    uno_autonomy_state: int = 0
    uno_guard_level: int = 0
    command_source: str = ""
    no_return_margin_m: float = math.inf
    drop_weight_released: bool = False   # the driver released it or the Uno reports it gone
    drop_weight_reason: str = ""         # vbs_drivers.drop_weight_policy
    pulses_started: int = 0              # the last timed pulse (AllocatorStatus.pulse_*)
    pulse_mass_kg: float = 0.0           # [kg] its model water, + fills
    pulse_flow_start_s: float = math.nan   # [s] when its water starts to flow
    pulse_flow_s: float = 0.0            # [s] how long it flows


@dataclass(frozen=True)
class TelemetryOutput:
    stamp_ns: int
    pressure: PressureEstimate
    tank: TankEstimate
    command: StampedCommand | None
    actuators: ActuatorEstimate
    pressure_valid: bool = True    # False: not a reading the transducer can give (unpublished)
    ballast_percent: float = math.nan
