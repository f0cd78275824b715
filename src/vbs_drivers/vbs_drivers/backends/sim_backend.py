"""Sim backend: telemetry from the plant's ``uno/telemetry`` topic, commands to its
``pump/command``/``valves/command`` topics. The node owns the topics and wires them here, so
this stays free of ROS: ``feed`` is called with each received frame."""
from __future__ import annotations

import threading
import time

from vbs_sim.plant import ActuatorCommand

from vbs_drivers.backends.base import Backend, FrameCallback, LinkHealth, Pulse
from vbs_drivers.telemetry import RawTelemetry


class SimBackend(Backend):
    kind = "sim"

    def __init__(self, link_timeout_s: float, clock=time.monotonic):
        self.link_timeout_s = link_timeout_s
        self._clock = clock
        self._on_frame: FrameCallback | None = None
        self._frames = 0
        self._sent = 0
        self._pulses = 0
        self._last_wall = float("nan")
        self._lock = threading.Lock()

    def start(self, on_frame: FrameCallback) -> None:
        self._on_frame = on_frame

    def feed(self, frame: RawTelemetry) -> None:
        """A frame arrived on uno/telemetry."""
        with self._lock:
            self._frames += 1
            self._last_wall = self._clock()
        if self._on_frame is not None:
            self._on_frame(frame)

    def send(self, command: ActuatorCommand, pulse: Pulse | None = None) -> None:
        # the node publishes pump/command and valves/command itself (a pulse as the
        # message's pulse_ms); here only the counts
        with self._lock:
            self._sent += 1
            self._pulses += pulse is not None

    def close(self) -> None:
        self._on_frame = None   # no thread, no port: just stop delivering

    def health(self) -> LinkHealth:
        with self._lock:
            since = self._clock() - self._last_wall if self._frames else float("inf")
            frames, sent, pulses = self._frames, self._sent, self._pulses
        connected = since <= self.link_timeout_s
        state = "streaming" if connected else ("no_telemetry" if frames == 0 else "stale")
        return LinkHealth(backend=self.kind, connected=connected, state=state, frames=frames,
                          commands_sent=sent, seconds_since_frame=since, pulses_sent=pulses)
