"""Valve/pump sequencing of the ballast hydraulics.

Rules (what a solenoid valve and a diaphragm pump need to survive):
- the path valve opens before the pump starts, and the pump only starts after the valve has
  had ``valve_settle_s`` to open;
- the pump stops before the valve closes, and the valve closes ``valve_settle_s`` after;
- the fill and drain valves are never open together (a reversal goes through "all closed"
  for ``valve_settle_s``, so the closing valve has shut before the other opens);
- the pump never runs with its path valve closed.

Time is whatever clock the caller uses (simulated or wall time), in seconds. Called with
``t_s=None`` the sequencer applies the same order of transitions but with the settle time
taken as elapsed, so one call goes straight to the wanted state (for simple batch use).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from vbs_sim.plant import ActuatorCommand


class Phase(enum.Enum):
    CLOSED = "closed"      # pump off, both valves closed
    OPENING = "opening"    # path valve open, pump off, waiting for the valve to settle
    RUNNING = "running"    # path valve open, pump on
    STOPPING = "stopping"  # pump off, path valve still open, waiting before closing it


@dataclass(frozen=True)
class SequencerState:
    phase: Phase
    direction: int        # path in use: +1 fill, -1 drain, 0 none
    phase_start_s: float  # when the phase began [s] (NaN when driven without time)


class PumpValveSequencer:
    """State machine from a wanted (direction, voltage) to a safe ActuatorCommand."""

    _MAX_TRANSITIONS = 6  # a reversal needs 4: RUNNING->STOPPING->CLOSED->OPENING->RUNNING

    def __init__(self, valve_settle_s: float):
        if not (math.isfinite(valve_settle_s) and valve_settle_s >= 0.0):
            raise ValueError(f"valve_settle_s must be finite and >= 0 s, got {valve_settle_s!r}")
        self.valve_settle_s = valve_settle_s
        self._phase = Phase.CLOSED
        self._direction = 0
        self._t0 = math.nan

    @property
    def state(self) -> SequencerState:
        return SequencerState(self._phase, self._direction, self._t0)

    @property
    def settling(self) -> bool:
        """True while a wanted pump start or valve close waits for the settle time."""
        return self._phase in (Phase.OPENING, Phase.STOPPING)

    def closed_and_settled(self, t_s: float | None) -> bool:
        """Pump off, both valves closed for at least the settle time: a timed pulse (which
        the Uno sequences itself) may start."""
        return self._phase is Phase.CLOSED and self._settled(t_s)

    def reset(self) -> None:
        self._phase, self._direction, self._t0 = Phase.CLOSED, 0, math.nan

    def _settled(self, t_s: float | None) -> bool:
        if t_s is None or math.isnan(self._t0):
            return True
        if t_s < self._t0:  # the clock went back (sim restarted): restart the wait
            self._t0 = t_s
        return t_s - self._t0 >= self.valve_settle_s

    def _enter(self, phase: Phase, direction: int, t_s: float | None) -> None:
        self._phase, self._direction = phase, direction
        self._t0 = math.nan if t_s is None else t_s

    def _transition(self, want_dir: int, t_s: float | None) -> bool:
        """One transition towards want_dir; returns whether the state changed."""
        phase, d = self._phase, self._direction
        if phase is Phase.CLOSED:
            # a valve that just closed gets its settle time before the other one opens
            if want_dir != 0 and self._settled(t_s):
                self._enter(Phase.OPENING, want_dir, t_s)
                return True
            return False
        if phase is Phase.OPENING:
            if want_dir != d:  # pump never started: the valve may close at once
                self._enter(Phase.CLOSED, 0, t_s)
                return True
            if self._settled(t_s):
                self._enter(Phase.RUNNING, d, t_s)
                return True
            return False
        if phase is Phase.RUNNING:
            if want_dir != d:
                self._enter(Phase.STOPPING, d, t_s)
                return True
            return False
        # STOPPING
        if want_dir == d:  # valve still open: the pump may restart at once
            self._enter(Phase.RUNNING, d, t_s)
            return True
        if self._settled(t_s):
            self._enter(Phase.CLOSED, 0, t_s)
            return True
        return False

    def step(self, want_direction: int, voltage_v: float, t_s: float | None = None
             ) -> ActuatorCommand:
        """Advance towards pump direction ``want_direction`` (+1/-1/0) at ``voltage_v``."""
        if want_direction not in (-1, 0, 1):
            raise ValueError(f"want_direction must be -1, 0 or +1, got {want_direction!r}")
        for _ in range(self._MAX_TRANSITIONS):
            if not self._transition(want_direction, t_s):
                break
        d = self._direction
        pump_on = self._phase is Phase.RUNNING
        return ActuatorCommand(
            pump_voltage_v=voltage_v if pump_on else 0.0,
            pump_direction=d if pump_on else 0,
            fill_valve_open=d == 1,
            drain_valve_open=d == -1,
        )
