"""Faults of the plant's hardware, injected where the hardware fails (issue 10).

A fault drill, a test or a mission's ``faults:`` schedule breaks the simulated hardware, never
the software above it: the driver and the controller must notice from what they measure.

| kind | acts on | value |
|---|---|---|
| ``pump_failure`` | the pump draws its no-load power but moves no water (a broken coupling) | - |
| ``fill_valve_stuck_open`` / ``_closed`` | the fill solenoid stays open / closed whatever the Uno drives | - |
| ``drain_valve_stuck_open`` / ``_closed`` | the drain solenoid likewise | - |
| ``sensor_freeze`` | the transducer's output stays at the voltage it had (bit-identical readings) | - |
| ``sensor_bias`` | the transducer reads deeper by the value | [m], + deeper |
| ``sensor_noise`` | the transducer's noise std is multiplied by the value | [-] |
| ``leak`` | sea water leaks into the tank past the flow sensor | [kg/s] |
| ``link_loss`` | the Uno receives no command and sends no telemetry (the plant node's Uno stage) | - |
| ``clear`` | ends every active fault | - |

``duration_s`` 0 keeps a fault until cleared. The names are those of
``vbs_interfaces/srv/InjectFault`` (``KIND_<NAME>``), whose numbers the plant node maps.

The plant asks one object, ``Plant(..., faults=PlantFaults(...))``: ``observe(t_s, depth_m)``
at the start of every step (scheduled faults start, timed ones end), then the cached state
(``command(cmd)``, ``pump_failed``, ``leak_kgps``, ``transducer_voltage_v``) during the step.
``inject``/``clear`` may be called from another thread (a ROS service): they queue, and the
next ``observe`` applies them, so the physics sees a fault change only between steps.

A schedule (a mission's ``faults:`` list) is ``schedule_from_list(items)``: each item a
mapping ``{kind, value, duration_s}`` plus one trigger, ``at_s`` (plant time) or
``at_depth_m`` (true depth, with ``direction`` descending: the first time the vehicle is at
least that deep, or ascending: the first time it comes back up to it after having been
``ASCENT_ARM_M`` deeper) and ``delay_s`` after the trigger. Bad items: ``ParameterError``,
one line naming the item and the key. No ROS in here.
"""
from __future__ import annotations

import random
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from vbs_sim.parameters import ParameterError, ParamSpec, validate
from vbs_sim.sensors import PressureTransducer

CLEAR = "clear"
PUMP_FAILURE = "pump_failure"
FILL_VALVE_STUCK_OPEN = "fill_valve_stuck_open"
FILL_VALVE_STUCK_CLOSED = "fill_valve_stuck_closed"
DRAIN_VALVE_STUCK_OPEN = "drain_valve_stuck_open"
DRAIN_VALVE_STUCK_CLOSED = "drain_valve_stuck_closed"
SENSOR_FREEZE = "sensor_freeze"
SENSOR_BIAS = "sensor_bias"
SENSOR_NOISE = "sensor_noise"
LEAK = "leak"
LINK_LOSS = "link_loss"
KINDS: tuple[str, ...] = (CLEAR, PUMP_FAILURE, FILL_VALVE_STUCK_OPEN, FILL_VALVE_STUCK_CLOSED,
                          DRAIN_VALVE_STUCK_OPEN, DRAIN_VALVE_STUCK_CLOSED, SENSOR_FREEZE,
                          SENSOR_BIAS, SENSOR_NOISE, LEAK, LINK_LOSS)
# the value each kind takes: (unit, lo, hi, doc); kinds not listed take none (0)
VALUE_SPECS: dict[str, ParamSpec] = {
    SENSOR_BIAS: ParamSpec("value", 0.0, "m", -100.0, 100.0, doc="depth bias, + reads deeper"),
    SENSOR_NOISE: ParamSpec("value", 1.0, "-", 0.0, 1000.0, doc="noise std multiplier"),
    LEAK: ParamSpec("value", 0.0, "kg/s", 0.0, 1.0, doc="sea water into the tank"),
}
DESCENDING, ASCENDING = "descending", "ascending"
ASCENT_ARM_M = 1.0      # [m] an ascending trigger arms once the vehicle was this much deeper
STUCK = {FILL_VALVE_STUCK_OPEN: ("fill", True), FILL_VALVE_STUCK_CLOSED: ("fill", False),
         DRAIN_VALVE_STUCK_OPEN: ("drain", True), DRAIN_VALVE_STUCK_CLOSED: ("drain", False)}


@dataclass(frozen=True)
class Fault:
    """One hardware fault: its kind (one of KINDS), value (see VALUE_SPECS) and how long it
    lasts (0 = until cleared)."""
    kind: str
    value: float = 0.0
    duration_s: float = 0.0

    def __post_init__(self) -> None:
        checked = check_fault({"kind": self.kind, "value": self.value,
                               "duration_s": self.duration_s})
        object.__setattr__(self, "value", checked["value"])
        object.__setattr__(self, "duration_s", checked["duration_s"])

    def describe(self) -> str:
        spec = VALUE_SPECS.get(self.kind)
        text = self.kind + (f" {self.value:g} {spec.unit}" if spec else "")
        return text + (f" for {self.duration_s:g} s" if self.duration_s else "")


@dataclass(frozen=True)
class Trigger:
    """When a scheduled fault starts: at plant time ``at_s``, or ``delay_s`` after the true
    depth first reaches ``at_depth_m`` going ``direction``."""
    at_s: float | None = None
    at_depth_m: float | None = None
    direction: str = DESCENDING
    delay_s: float = 0.0

    def describe(self) -> str:
        if self.at_s is not None:
            return f"at t = {self.at_s:g} s"
        after = f" + {self.delay_s:g} s" if self.delay_s else ""
        return f"at {self.at_depth_m:g} m {self.direction}{after}"


@dataclass(frozen=True)
class ScheduledFault:
    fault: Fault
    trigger: Trigger


_COMMON = (ParamSpec("kind", choices=KINDS[1:], kind="string", doc="what fails"),
           ParamSpec("duration_s", 0.0, "s", 0.0, 1e6, doc="how long; 0 = until cleared"))
SCHEDULE_SPECS: tuple[ParamSpec, ...] = (
    _COMMON[0], ParamSpec("value", 0.0, "-", doc="the kind's value (see vbs_sim.faults)"),
    _COMMON[1],
    ParamSpec("at_s", -1.0, "s", -1.0, 1e7, doc="plant time it starts; < 0: at_depth_m"),
    ParamSpec("at_depth_m", -1.0, "m", -1.0, 1000.0,
              doc="true depth that starts it (with direction, delay_s); < 0: at_s"),
    ParamSpec("direction", DESCENDING, choices=(DESCENDING, ASCENDING),
              doc="at_depth_m going down or coming back up"),
    ParamSpec("delay_s", 0.0, "s", 0.0, 1e6, doc="after the depth trigger"),
)


def check_fault(values: Mapping[str, Any], *, clear_allowed: bool = True) -> dict[str, Any]:
    """``{kind, value, duration_s}`` checked and converted (ParameterError, one line)."""
    kinds = KINDS if clear_allowed else KINDS[1:]
    kind = ParamSpec("kind", choices=kinds, kind="string").check(values.get("kind"))
    out = {"kind": kind, "duration_s": _COMMON[1].check(values.get("duration_s", 0.0))}
    spec = VALUE_SPECS.get(kind)
    value = values.get("value", spec.default if spec else 0.0)
    if spec is None:
        if value not in (0, 0.0, None):
            raise ParameterError(f"value = {value!r}: {kind} takes no value (allowed 0)")
        out["value"] = 0.0
    else:
        try:
            out["value"] = spec.check(value)
        except ParameterError as exc:
            raise ParameterError(f"{kind} {exc}") from None
    return out


def schedule_from_list(items: Sequence[Mapping[str, Any]] | None) -> tuple[ScheduledFault, ...]:
    """A ``faults:`` list checked (ParameterError naming ``fault <n>`` and the key)."""
    if items is None:
        return ()
    if not isinstance(items, list | tuple):
        raise ParameterError(f"faults = {items!r}: expected a list of {{kind, at_s | "
                             "at_depth_m, ...}}")
    out = []
    for i, item in enumerate(items):
        where = f"fault {i + 1}"
        if not isinstance(item, Mapping):
            raise ParameterError(f"{where}: expected a mapping {{kind, at_s | at_depth_m, ...}}")
        try:
            v = validate(SCHEDULE_SPECS, dict(item))
            fault = Fault(**check_fault({k: v[k] for k in ("kind", "value", "duration_s")},
                                        clear_allowed=False))
            if (v["at_s"] >= 0.0) == (v["at_depth_m"] >= 0.0):
                raise ParameterError("give exactly one trigger: at_s [s] >= 0 or "
                                     "at_depth_m [m] >= 0")
            if v["at_s"] >= 0.0 and ("direction" in item or "delay_s" in item):
                raise ParameterError("direction and delay_s go with at_depth_m, not at_s")
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None
        trigger = (Trigger(at_s=v["at_s"]) if v["at_s"] >= 0.0 else
                   Trigger(at_depth_m=v["at_depth_m"], direction=v["direction"],
                           delay_s=v["delay_s"]))
        out.append(ScheduledFault(fault, trigger))
    return tuple(out)


@dataclass
class _Active:
    fault: Fault
    since_s: float


class TriggerWatch:
    """Watches one Trigger: ``due(t_s, depth_m)`` (call it every step, in time order) is
    True from the moment it fires on. The plant's schedule and the fault matrix (which kills
    processes at the same phases) use it."""

    def __init__(self, trigger: Trigger):
        self.trigger = trigger
        self.armed = trigger.direction == DESCENDING
        self.due_s: float | None = trigger.at_s

    def due(self, t_s: float, depth_m: float) -> bool:
        trig = self.trigger
        if self.due_s is None:
            target = trig.at_depth_m
            if trig.direction == DESCENDING:
                reached = depth_m >= target
            else:
                self.armed = self.armed or depth_m >= target + ASCENT_ARM_M
                reached = self.armed and depth_m <= target
            if reached:
                self.due_s = t_s + trig.delay_s
        return self.due_s is not None and t_s >= self.due_s - 1e-9


class _Pending(TriggerWatch):
    """A scheduled fault waiting for its trigger."""

    def __init__(self, item: ScheduledFault):
        super().__init__(item.trigger)
        self.item = item


class PlantFaults:
    """The faults of one plant: the active ones, a schedule, and what they do.

    Read by the plant during a step (set by ``observe``): ``pump_failed``, ``leak_kgps``,
    ``link_lost``, ``sensor_faulty``; ``command(cmd)`` applies stuck valves.
    """

    def __init__(self, schedule: Iterable[ScheduledFault] = ()):
        self._lock = threading.Lock()
        self._queue: list[tuple[str, Fault | None]] = []
        self._pending = [_Pending(s) for s in schedule]
        self.active: list[_Active] = []
        self.events: list[tuple[float, str]] = []    # (plant time, what happened), drained
        self.pump_failed = False
        self.leak_kgps = 0.0
        self.link_lost = False
        self.sensor_faulty = False
        self._stuck: dict[str, bool] = {}
        self._bias_m = 0.0
        self._noise_factor = 1.0
        self._freeze = False
        self._frozen_v: float | None = None

    # --- from outside (any thread) ------------------------------------------------------
    def inject(self, fault: Fault) -> str:
        """Queue a fault (``clear`` ends every active fault); returns what will happen."""
        with self._lock:
            self._queue.append(("clear", None) if fault.kind == CLEAR else ("start", fault))
        return "clear every fault" if fault.kind == CLEAR else f"inject {fault.describe()}"

    def clear(self) -> None:
        self.inject(Fault(CLEAR))

    def drain_events(self) -> list[tuple[float, str]]:
        with self._lock:
            events, self.events = self.events, []
        return events

    @property
    def scheduled(self) -> list[ScheduledFault]:
        return [p.item for p in self._pending]

    def describe_active(self) -> str:
        return ", ".join(a.fault.describe() for a in self.active) or "none"

    # --- from the plant, between steps --------------------------------------------------
    def observe(self, t_s: float, depth_m: float) -> None:
        """Start the queued and scheduled faults that are due, end the expired ones."""
        with self._lock:
            queue, self._queue = self._queue, []
        changed = bool(queue)
        for action, fault in queue:
            if action == "clear":
                self._end([a for a in self.active], t_s, "cleared")
            else:
                self._start(fault, t_s, "injected")
        for p in [p for p in self._pending if p.due(t_s, depth_m)]:
            self._pending.remove(p)
            self._start(p.item.fault, t_s, f"scheduled {p.item.trigger.describe()}")
            changed = True
        expired = [a for a in self.active if a.fault.duration_s
                   and t_s >= a.since_s + a.fault.duration_s - 1e-9]
        if expired:
            self._end(expired, t_s, "ended")
            changed = True
        if changed:
            self._refresh()

    def _start(self, fault: Fault, t_s: float, how: str) -> None:
        # one fault per kind (a valve's two stuck states exclude each other)
        same = [a for a in self.active if a.fault.kind == fault.kind
                or (fault.kind in STUCK and a.fault.kind in STUCK
                    and STUCK[a.fault.kind][0] == STUCK[fault.kind][0])]
        self.active = [a for a in self.active if a not in same]
        self.active.append(_Active(fault, t_s))
        self._log(t_s, f"fault {fault.describe()} {how}")

    def _end(self, ended: list[_Active], t_s: float, how: str) -> None:
        for a in ended:
            self.active.remove(a)
            self._log(t_s, f"fault {a.fault.kind} {how}")

    def _log(self, t_s: float, text: str) -> None:
        with self._lock:
            self.events.append((t_s, text))

    def _refresh(self) -> None:
        kinds = {a.fault.kind: a.fault for a in self.active}
        self.pump_failed = PUMP_FAILURE in kinds
        self.leak_kgps = kinds[LEAK].value if LEAK in kinds else 0.0
        self.link_lost = LINK_LOSS in kinds
        self._stuck = dict(STUCK[k] for k in kinds if k in STUCK)
        self._bias_m = kinds[SENSOR_BIAS].value if SENSOR_BIAS in kinds else 0.0
        self._noise_factor = kinds[SENSOR_NOISE].value if SENSOR_NOISE in kinds else 1.0
        if SENSOR_FREEZE not in kinds:
            self._frozen_v = None
        self._freeze = SENSOR_FREEZE in kinds
        self.sensor_faulty = self._freeze or SENSOR_BIAS in kinds or SENSOR_NOISE in kinds

    # --- what the faults do (the plant calls these during a step) -----------------------
    def command(self, cmd):
        """The actuator command as the hardware executes it (stuck valves)."""
        if not self._stuck:
            return cmd
        return replace(cmd, fill_valve_open=self._stuck.get("fill", cmd.fill_valve_open),
                       drain_valve_open=self._stuck.get("drain", cmd.drain_valve_open))

    def transducer_voltage_v(self, transducer: PressureTransducer, p_abs_pa: float,
                             density_kgpm3: float, gravity_mps2: float,
                             rng: random.Random | None, noise: bool = True) -> float:
        """The transducer's output [V] with the sensor faults (freeze holds the first value
        it gives after the fault started; bias adds rho g bias to the pressure)."""
        if self._freeze and self._frozen_v is not None:
            return self._frozen_v
        p = p_abs_pa + density_kgpm3 * gravity_mps2 * self._bias_m
        v = transducer.ideal_voltage_v(p)
        if noise and rng is not None and transducer.noise_std_v > 0.0:
            v += rng.gauss(0.0, transducer.noise_std_v * self._noise_factor)
        v = min(max(v, 0.0), transducer.supply_v)
        if self._freeze:
            self._frozen_v = v
        return v


def load_schedule(path: str | Path) -> tuple[ScheduledFault, ...]:
    """The ``faults:`` list of a YAML file (a mission file); () when it has none."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f"{path}: cannot read a fault schedule: "
                             f"{' '.join(str(exc).split())}") from None
    if not isinstance(data, Mapping):
        raise ParameterError(f"{path}: expected a mapping with a 'faults' list")
    try:
        return schedule_from_list(data.get("faults"))
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None
