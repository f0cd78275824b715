"""A timed mass step's water as the tank takes it in: a ramp over the pulse, not a jump.

The driver reports a mass step (ActuatorState.last_step_id / last_step_mass_kg) once it has
started its pulse; the water then flows for the pulse's length (the valve alone where the
pressures push that way, else the pump: vbs_control.hold.HoldRegulator.step_duration_s; a
landing's 110 g at 30 m runs 1.6 s). Added to the estimate at once, a long step put the
water up to the whole step ahead of the tank; the flow count then pulled it back and the
estimate followed the count a period late (its update comes after the period's depth
sample): dB 5 g behind the truth through a landing's ramp in the simulated graph, 15 g in
HIL, a velocity error of 2-4 mm/s when the ramp ended (eq. 17 integrated), which the hold
then chased with extra steps. Here the step goes into the estimator's prediction as the
known flow it is (``due_kg`` per period), from its start:

    start = max(sent + step_latency_s, reported - period)

(sent: the control period that sent the step; reported: the actuator state that first
carries it, at most a period after its pulse started; a step the drain path's proof held
back is reported when it is finally done). What a late report missed goes in at once.
No ROS in here.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class StepRamp:
    """The water of the step in flight [kg] over [start_s, start_s + duration_s]."""

    mass_kg: float = 0.0
    start_s: float = math.inf
    duration_s: float = 0.0
    taken_kg: float = 0.0

    def report(self, mass_kg: float, sent_s: float, latency_s: float, reported_s: float,
               period_s: float, duration_s: float, now_s: float) -> float:
        """The driver reported a new step (module docstring); returns the water to add at
        once [kg]: what was left of the previous step and what this one moved by ``now_s``
        (the estimate's time)."""
        start_s = max(sent_s + latency_s, reported_s - period_s)
        return self.start(mass_kg, start_s, duration_s) + self.due_kg(now_s)

    def start(self, mass_kg: float, start_s: float, duration_s: float) -> float:
        """A new step; returns what was left of the previous one [kg] (its pulse has ended:
        the driver starts a step only after the last pulse)."""
        left = self.mass_kg - self.taken_kg
        self.mass_kg, self.start_s, self.taken_kg = float(mass_kg), float(start_s), 0.0
        self.duration_s = max(float(duration_s), 0.0) if math.isfinite(duration_s) else 0.0
        return left

    def due_kg(self, until_s: float) -> float:
        """The step's water that has flowed by ``until_s`` and was not taken yet [kg]."""
        if self.mass_kg == self.taken_kg or until_s <= self.start_s:
            return 0.0
        frac = 1.0 if self.duration_s <= 0.0 else min((until_s - self.start_s)
                                                      / self.duration_s, 1.0)
        due = self.mass_kg * frac - self.taken_kg
        self.taken_kg += due
        return due


class StepLedger:
    """The mass steps this controller sent (BallastCommand.step_id, numbered on from what a
    previous life of ours sent) and the ones the driver reported done, each reported once."""

    def __init__(self):
        self.step_id = 0                  # of the last step sent
        self.mass_kg = 0.0                # [kg] its mass (repeated until the next one)
        self.sent_s = -math.inf           # [s] when it was sent
        self.seen: int | None = None      # ActuatorState.last_step_id accounted for
        self.ramp = StepRamp()

    def send(self, mass_kg: float, t_s: float) -> None:
        self.step_id += 1
        self.mass_kg, self.sent_s = float(mass_kg), t_s

    def reported(self, step_id: int, mass_kg: float, latency_s: float, reported_s: float,
                 period_s: float, duration_s: Callable[[], float], now_s: float) -> float:
        """The driver's last step; returns the water to add to the estimate at once [kg]
        (StepRamp.report; 0 when the step is not new). ``duration_s``: its pulse's length
        [s], asked only for a new step (every actuator state calls this)."""
        if self.seen is None:
            self.seen = step_id
            self.step_id = max(self.step_id, step_id)
            return 0.0
        if step_id == self.seen:
            return 0.0
        self.seen = step_id
        sent_s = self.sent_s if step_id == self.step_id else -math.inf
        return self.ramp.report(mass_kg, sent_s, latency_s, reported_s, period_s,
                                duration_s(), now_s)
