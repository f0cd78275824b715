"""Supervision of the graph's processes: a policy per node, respawn with backoff, and the
record of every death and restart (issue 10: "the vehicle first"). No ROS here: the
launcher runs it, ``nodes/supervisor_node.py`` puts it on ``/diagnostics`` (status
``vbs: supervisor``) and drives the lifecycle transitions of managed nodes.

The policy of the default graph (``POLICIES``):

| node | on death | why |
|---|---|---|
| plant | ends the run | it is the water: nothing to supervise without it |
| driver | respawn with backoff | vehicle control; the respawned driver recovers its tank state from the Uno (and is configured/activated again when it is a lifecycle node) |
| depth_controller | respawn with backoff | vehicle control; resumes the active goal or holds depth from its `state_file` |
| recorder | respawn with backoff, `resume:=true` | records only: the new one repairs the killed file and continues the bag in the next split file |
| mission | respawn with backoff | plans only; resumes its leg from its `state_file`. Its exit 0/1 (all legs done / a leg failed) is the normal end of the run |
| any other (``DEFAULT_POLICY``) | respawn with backoff | not vehicle control (WARN while down) |

Backoff: ``backoff_initial_s``, doubled at every death up to ``backoff_max_s``, back to the
initial value once a process ran ``stable_s``. A process that refuses its configuration
(exit 2) is not respawned (respawning cannot help): ERROR until the run ends.
"""
from __future__ import annotations

import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

RESPAWN = "respawn"
END_RUN = "end_run"
OK, WARN, ERROR = 0, 1, 2
CONFIGURATION_EXIT = 2
RUNNING, WAITING, ENDED, GAVE_UP, STOPPED = "running", "waiting", "ended", "gave up", "stopped"


class Process(Protocol):
    pid: int

    def poll(self) -> int | None: ...


@dataclass(frozen=True)
class Policy:
    """What the supervisor does when one node's process exits."""
    on_death: str                        # RESPAWN or END_RUN
    vehicle_control: bool = False        # down = ERROR (else WARN): the vehicle needs it
    end_codes: tuple[int, ...] = ()      # exit codes that are the run's normal end
    respawn_params: tuple[str, ...] = ()  # "name:=value" given to a respawned process
    backoff_initial_s: float = 0.5       # [s, wall]
    backoff_max_s: float = 8.0           # [s, wall]
    stable_s: float = 30.0               # [s, wall] a run this long resets the backoff

    def __post_init__(self) -> None:
        if self.on_death not in (RESPAWN, END_RUN):
            raise ValueError(f"on_death = {self.on_death!r}: allowed {RESPAWN}, {END_RUN}")
        if not 0.0 < self.backoff_initial_s <= self.backoff_max_s:
            raise ValueError("backoff: need 0 < backoff_initial_s <= backoff_max_s")


DEFAULT_POLICY = Policy(RESPAWN)   # a node with no policy of its own (a viewer): respawned, WARN
POLICIES: dict[str, Policy] = {
    "plant": Policy(END_RUN, vehicle_control=True),
    "driver": Policy(RESPAWN, vehicle_control=True),
    "depth_controller": Policy(RESPAWN, vehicle_control=True),
    "recorder": Policy(RESPAWN, respawn_params=("resume:=true",)),
    "mission": Policy(RESPAWN, end_codes=(0, 1)),
}


@dataclass(frozen=True)
class Event:
    """A death, a restart or a lifecycle step, on the launcher's wall clock."""
    t_s: float           # [s, wall] since the supervisor started
    node: str
    what: str            # started, died, respawned, ended, gave_up, lifecycle
    text: str
    level: int = OK


@dataclass(frozen=True)
class RunEnd:
    code: int
    reason: str


@dataclass
class Child:
    name: str
    policy: Policy
    proc: Process | None = None
    state: str = STOPPED
    starts: int = 0
    started_at: float = 0.0
    next_start_at: float = 0.0
    backoff_s: float = 0.0
    last_exit: str = ""
    managed: str = ""            # lifecycle: "", "active", "unmanaged", "failed: ..."

    @property
    def restarts(self) -> int:
        return max(0, self.starts - 1)


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit {code}"


@dataclass
class Supervisor:
    """Starts the children through ``start(name, respawn) -> Process``, watches them with
    ``poll()`` (call it often; it returns a RunEnd when the run must end) and keeps the
    ``events``; ``on_event`` hears each one as it happens."""
    policies: dict[str, Policy]
    start: Callable[[str, bool], Process]
    clock: Callable[[], float] = time.monotonic
    on_event: Callable[[Event], None] = lambda event: None
    children: dict[str, Child] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    stopping: bool = False

    def __post_init__(self) -> None:
        self.t0 = self.clock()
        self.children = {n: Child(n, p, backoff_s=p.backoff_initial_s)
                         for n, p in self.policies.items()}

    def start_all(self) -> None:
        for child in self.children.values():
            self._start(child, respawn=False)

    def _start(self, child: Child, respawn: bool) -> None:
        child.proc = self.start(child.name, respawn)
        child.starts += 1
        child.state, child.started_at, child.managed = RUNNING, self.clock(), ""
        what = "respawned" if respawn else "started"
        self._event(child, what, f"{what} {child.name} (pid {child.proc.pid}"
                    + (f", restart {child.restarts})" if respawn else ")"))

    def _event(self, child: Child, what: str, text: str, level: int = OK) -> None:
        event = Event(self.clock() - self.t0, child.name, what, text, level)
        self.events.append(event)
        self.on_event(event)

    def note(self, name: str, what: str, text: str, level: int = OK) -> None:
        """An event from outside (the lifecycle manager)."""
        self._event(self.children[name], what, text, level)

    def poll(self) -> RunEnd | None:
        now = self.clock()
        for child in self.children.values():
            if child.state == RUNNING and child.proc is not None:
                code = child.proc.poll()
                if code is not None:
                    end = self._died(child, code, now)
                    if end is not None:
                        return end
            elif child.state == WAITING and now >= child.next_start_at and not self.stopping:
                self._start(child, respawn=True)
        return None

    def _died(self, child: Child, code: int, now: float) -> RunEnd | None:
        child.last_exit = describe_exit(code)
        ran = now - child.started_at
        p = child.policy
        if code in p.end_codes:
            child.state = ENDED
            self._event(child, "ended", f"{child.name} finished ({child.last_exit})")
            return RunEnd(code, f"{child.name} finished ({child.last_exit})")
        level = ERROR if p.vehicle_control else WARN
        if self.stopping:
            child.state = STOPPED
            return None
        if p.on_death == END_RUN:
            child.state = STOPPED
            self._event(child, "died", f"{child.name} died ({child.last_exit}) after {ran:.1f} s:"
                        " the run ends", ERROR)
            return RunEnd(1, f"{child.name} died ({child.last_exit})")
        if code == CONFIGURATION_EXIT:
            child.state = GAVE_UP
            self._event(child, "gave_up", f"{child.name} refused its configuration "
                        f"({child.last_exit}) after {ran:.1f} s: not respawned", ERROR)
            return None
        if ran >= p.stable_s:
            child.backoff_s = p.backoff_initial_s
        delay = child.backoff_s
        child.backoff_s = min(2.0 * child.backoff_s, p.backoff_max_s)
        child.state, child.next_start_at = WAITING, now + delay
        self._event(child, "died", f"{child.name} died ({child.last_exit}) after {ran:.1f} s: "
                    f"respawn in {delay:.1f} s", level)
        return None

    def running(self) -> dict[str, Process]:
        return {n: c.proc for n, c in self.children.items()
                if c.proc is not None and c.state == RUNNING}

    def status(self) -> tuple[int, str, list[tuple[str, str]]]:
        """(level, message, key/values) of the ``vbs: supervisor`` diagnostic status."""
        level, problems, values = OK, [], []
        for c in self.children.values():
            if c.state in (WAITING, GAVE_UP) or (c.state == STOPPED and not self.stopping
                                                 and c.starts):
                lvl = ERROR if c.policy.vehicle_control else WARN
                level = max(level, lvl)
                problems.append(f"{c.name} {c.state} ({c.last_exit})")
            if c.managed.startswith("failed"):
                level = max(level, ERROR)
                problems.append(f"{c.name} lifecycle {c.managed}")
            values += [(c.name, c.state), (f"{c.name}.pid", str(c.proc.pid if c.proc else "")),
                       (f"{c.name}.restarts", str(c.restarts)),
                       (f"{c.name}.last_exit", c.last_exit or "-")]
            if c.managed:
                values.append((f"{c.name}.lifecycle", c.managed))
        last = self.events[-1].text if self.events else ""
        values += [("events", str(len(self.events))), ("last_event", last)]
        if problems:
            message = "; ".join(problems)
        elif self.stopping:
            message = "shutting down"
        else:
            restarts = sum(c.restarts for c in self.children.values())
            message = (f"{len(self.children)} nodes up" + (f", {restarts} restart(s)"
                                                            if restarts else ""))
        return level, message, values
