"""The backend interface of the driver (no ROS): raw telemetry in, actuator commands out.

A backend delivers ``RawTelemetry`` frames to the callback given to ``start`` and accepts
``ActuatorCommand``s through ``send``. The sim backend's frames come from the plant's
``uno/telemetry`` topic (the node wires it); the serial backend talks to the Uno firmware.
"""
from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass

from vbs_sim.plant import ActuatorCommand
from vbs_uno.guard import GuardConfig

from vbs_drivers.telemetry import RawTelemetry

FrameCallback = Callable[[RawTelemetry], None]


@dataclass(frozen=True)
class Pulse:
    """A timed pulse the Uno runs on its 1 ms tick (docs/protocol.md, O and U)."""

    direction: int          # +1 fill, -1 drain
    voltage_v: float        # [V] pump voltage; 0: a valve pulse (pump off, valve open)
    duration_ms: int        # [ms] 1..PULSE_MS_MAX: valve open / pump running


@dataclass(frozen=True)
class LinkHealth:
    """State of the link to the sensors/actuators, reported on /diagnostics."""

    backend: str                   # "sim" | "serial"
    connected: bool
    state: str                     # e.g. "streaming", "waiting_banner", "disconnected"
    frames: int = 0                # telemetry frames received
    malformed_lines: int = 0       # lines that did not parse (noise, CRC, framing)
    naks: int = 0                  # commands the firmware refused
    timeouts: int = 0              # commands without ACK/NAK in time
    unmatched_replies: int = 0     # ACK/NAK not matching the command in flight (e.g. a NAK
                                   # with seq -1: the firmware could not trust a garbled line)
    reconnects: int = 0            # successful re-connections after a loss
    commands_sent: int = 0
    last_error: str = ""
    firmware_version: str = ""
    seconds_since_frame: float = float("inf")   # [s] wall time since the last frame
    # the firmware's depth guard (serial backend: read with G after the banner)
    guard_config: GuardConfig | None = None      # as the firmware reports it
    guard_crc: int | None = None                 # the banner's CRC-8 of it
    guard_crc_match: bool | None = None          # == the CRC of the profile's; None: unchecked
    pulses_sent: int = 0


class Backend(abc.ABC):
    """What the driver node needs of a backend."""

    kind: str = ""

    @abc.abstractmethod
    def start(self, on_frame: FrameCallback) -> None:
        """Begin delivering telemetry frames to ``on_frame`` (may be from another thread)."""

    @abc.abstractmethod
    def send(self, command: ActuatorCommand, pulse: Pulse | None = None) -> None:
        """Apply an actuator command (non-blocking; the latest command wins) and, if given,
        start one timed pulse (sent once; an idle command with it does not cancel it)."""

    @abc.abstractmethod
    def health(self) -> LinkHealth:
        """A snapshot of the link state."""

    @abc.abstractmethod
    def close(self) -> None:
        """Stop threads and release the port."""
