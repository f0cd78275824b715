"""A timed pulse's water as the tank takes it in: a ramp over the pulse, not a jump.

The driver reports every timed pulse it starts, whoever asked for it (ActuatorState
``pulses_started``, ``pulse_mass_kg``, ``pulse_flow_start``, ``pulse_flow_duration_s``): a
hold's mass step, the drain path's proof (a drain at the pump's top voltage, 1.1 s at 60 m)
and the proof's refill (which also carries a fill step the proof held back). While a pulse
runs the driver's applied command is idle (the Uno times the pulse), so without the report
the estimate learnt a pulse's water only from the flow count, a period late (its update comes
after the period's depth sample) and in 2.3 g pulses:
- a step added at once when reported put the water up to the whole step ahead of the tank
  (a landing's 110 g at 30 m runs 1.6 s): dB 5 g behind the truth through the ramp in the
  simulated graph, 15 g in HIL, 2-4 mm/s of velocity error when it ended (eq. 17);
- the proof's drain and refill were not predicted at all: at 59.5 m a 27 g proof left the
  velocity estimate 5-7 mm/s behind the truth, and the hold chased it out to -0.28 m.
Here each new pulse goes into the estimator's prediction as the known flow it is
(``due_kg`` per period), from the driver's own start (plus ``latency_s``, the link's: 0 in
the simulated graph, ~0.1 s in HIL) over the driver's flow duration. What the estimate's time
has already passed goes in at once. A pulse that a later non-idle command cancels (a new
goal's rate mid-pulse) goes on in the ramp: the flow count's update corrects the estimate
once it differs by more than a pulse (vbs_control.estimator). No ROS in here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class StepRamp:
    """The water of the pulse in flight [kg] over [start_s, start_s + duration_s]."""

    mass_kg: float = 0.0
    start_s: float = math.inf
    duration_s: float = 0.0
    taken_kg: float = 0.0

    def start(self, mass_kg: float, start_s: float, duration_s: float) -> float:
        """A new pulse; returns what was left of the previous one [kg] (its pulse has ended:
        the driver starts a pulse only after the last one)."""
        left = self.mass_kg - self.taken_kg
        self.mass_kg, self.start_s, self.taken_kg = float(mass_kg), float(start_s), 0.0
        self.duration_s = max(float(duration_s), 0.0) if math.isfinite(duration_s) else 0.0
        return left

    def _fraction(self, t_s: float) -> float:
        if t_s <= self.start_s:
            return 0.0
        return 1.0 if self.duration_s <= 0.0 else min((t_s - self.start_s) / self.duration_s,
                                                      1.0)

    def left_s(self, now_s: float) -> float:
        """[s] until the pulse's water has all flowed (0: it has)."""
        return max(self.start_s + self.duration_s - now_s, 0.0) if self.mass_kg else 0.0

    def between_kg(self, from_s: float, until_s: float) -> float:
        """The pulse's water that flows between the two times [kg] (nothing is taken)."""
        return self.mass_kg * (self._fraction(until_s) - self._fraction(from_s))

    def due_kg(self, until_s: float) -> float:
        """The pulse's water that has flowed by ``until_s`` and was not taken yet [kg]."""
        if self.mass_kg == self.taken_kg or until_s <= self.start_s:
            return 0.0
        due = self.mass_kg * self._fraction(until_s) - self.taken_kg
        self.taken_kg += due
        return due


@dataclass(frozen=True)
class PulseReport:
    """The driver's last timed pulse (the ActuatorState fields of the module docstring)."""

    count: int                  # pulses_started
    mass_kg: float              # [kg] + fills
    flow_start_s: float         # [s] when its water starts to flow (nan: unknown)
    flow_s: float               # [s] for how long


class StepLedger:
    """The mass steps this controller sent (BallastCommand.step_id, numbered on from what a
    previous life of ours sent) and the driver's timed pulses, each taken once.

    A step held back by the driver (a fill past neutral waiting for the drain path's proof,
    vbs_drivers.pump_proof) is not done while other pulses run: the proof's drain, then the
    refill that puts its water back and carries the step. ``coming_kg`` is the water that
    refill will put back (minus the drains reported while the step waits); the step's mass
    may be planned again until the driver reports it done (``amend``: the same step_id with
    a new mass; the driver reads the mass when the refill starts, and ignores an amendment
    of a step it has done). Planned before the proof, the step was too small for the speed
    the proof's drain (18 g for 0.3-1 s) gave the vehicle: 2-4 mm/s at 30-60 m in the
    graph, and the hold needed one more step."""

    def __init__(self):
        self.step_id = 0                  # of the last step sent
        self.mass_kg = 0.0                # [kg] its mass (repeated until the next one)
        self.numbered = False             # step_id follows the driver's last_step_id
        self.pending = False              # the last step is not done yet
        self.coming_kg = 0.0              # [kg] water a held-back step's refill puts back
        self.pulses_seen: int | None = None
        self.ramp = StepRamp()

    def send(self, mass_kg: float) -> None:
        self.step_id += 1
        self.mass_kg = float(mass_kg)
        self.pending, self.coming_kg = True, 0.0

    def held_back(self, now_s: float) -> tuple[float, float] | None:
        """(coming_kg, [s] the running pulse still flows) while the last step waits behind
        other pulses (the proof), else None."""
        if not (self.pending and self.coming_kg):
            return None
        return self.coming_kg, self.ramp.left_s(now_s)

    def amend(self, mass_kg: float | None) -> None:
        if mass_kg is not None and self.pending:
            self.mass_kg = float(mass_kg)

    def driver_step(self, step_id: int) -> None:
        """The driver's last_step_id: the first one numbers our steps on from it; ours
        there is done."""
        if not self.numbered:
            self.numbered = True
            self.step_id = max(self.step_id, int(step_id))
        if int(step_id) == self.step_id:
            self.pending, self.coming_kg = False, 0.0

    def pulse(self, report: PulseReport, latency_s: float, now_s: float) -> float:
        """The driver's last pulse; returns the water to add to the estimate at once [kg]
        (the previous pulse's rest and what this one moved by ``now_s``, the estimate's
        time; 0 when the pulse is not new). The first report only sets the count: a pulse
        started before this controller ran is the flow count's. Call ``driver_step`` with
        the same actuator state first: a pulse that does our step is then not counted as
        the proof's."""
        if self.pulses_seen is None or report.count == self.pulses_seen:
            self.pulses_seen = report.count
            return 0.0
        self.pulses_seen = report.count
        if self.pending:                  # not ours: the proof's drain (module doc)
            self.coming_kg -= report.mass_kg
        start_s = report.flow_start_s if math.isfinite(report.flow_start_s) else now_s
        return (self.ramp.start(report.mass_kg, start_s + latency_s, report.flow_s)
                + self.ramp.due_kg(now_s))


class CountGate:
    """A frame's flow count waits for the same frame's actuator state: the driver publishes
    the count (TankState) before the actuator state that reports the frame's new pulse, so
    fused at once, a pulse's first water in the count was news the estimate followed, and
    the report then added it again (a landing's first period: 7 g twice, the count pulled
    it back a period later). ``count``/``actuators`` return the counts to fuse now (0 or 1;
    stamps in s, None: fuse at once); ``flush``: the one still waiting (its actuator state
    never came: fused at the next depth sample)."""

    def __init__(self):
        self.pending: tuple[float, float, float | None] | None = None
        self.actuators_s = -math.inf

    def count(self, water_mass_kg: float, variance_kg2: float, stamp_s: float | None):
        self.pending = (water_mass_kg, variance_kg2, stamp_s)
        return self.flush() if stamp_s is None or stamp_s <= self.actuators_s else []

    def actuators(self, stamp_s: float | None):
        self.actuators_s = math.inf if stamp_s is None else stamp_s
        waiting = self.pending is not None and (self.pending[2] is None
                                                or self.pending[2] <= self.actuators_s)
        return self.flush() if waiting else []

    def flush(self) -> list[tuple[float, float, float | None]]:
        pending, self.pending = self.pending, None
        return [] if pending is None else [pending]
