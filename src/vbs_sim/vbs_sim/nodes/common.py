"""What every node of the workspace shares (rclpy): parameters, ``main()``, stamps, diagnostics.

- ``declare_parameters(node, specs, checks=())``: declares each ``vbs_sim.parameters.ParamSpec``
  with a ParameterDescriptor (description, unit and range; ``read_only``: nothing changes a
  parameter behind the node's back; ``dynamic_typing``: a wrong-typed override such as
  ``-p x:=-1`` for a float reaches ``spec.check``, which converts or refuses it in one line,
  instead of rclpy's traceback) and returns the checked, converted values.
- ``run_node(factory)``: the one ``main()``: init, construct, spin (or ``node.run(executor)``
  for a node whose work ends: mission, replay, recorder), a clean exit on Ctrl-C and on
  external shutdown; a configuration error prints ``[<node>] configuration error: <one
  line>`` and returns 2, never a traceback.
- stamps: ``ns_to_stamp``, ``s_to_stamp``, ``stamp_to_ns``, ``stamp_to_s``.
- ``diagnostic_status(name, level, message, values, hardware_id)``.
"""
from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from vbs_sim.parameters import Check, ParameterError, ParamSpec, validate

NS_PER_S = 1_000_000_000
CONFIGURATION_EXIT = 2          # exit status of a node refusing its configuration
INT64_MAX = 2**63 - 1


# --- parameters ---------------------------------------------------------------------------
def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a spec: description (doc, unit, allowed), its range for
    tools, read-only, dynamically typed (``spec.check`` decides what a value may be)."""
    d = ParameterDescriptor(description=spec.describe(), additional_constraints=spec.allowed(),
                            read_only=True, dynamic_typing=True)
    if spec.lo is not None or spec.hi is not None:
        if spec.kind in ("double", "double_array"):
            d.floating_point_range = [FloatingPointRange(
                from_value=float("-inf") if spec.lo is None else float(spec.lo),
                to_value=float("inf") if spec.hi is None else float(spec.hi), step=0.0)]
        elif spec.kind == "integer":
            d.integer_range = [IntegerRange(
                from_value=-INT64_MAX if spec.lo is None else int(spec.lo),
                to_value=INT64_MAX if spec.hi is None else int(spec.hi), step=0)]
    return d


def declare_parameters(node: Node, specs: Iterable[ParamSpec],
                       checks: Iterable[Check] = ()) -> dict[str, Any]:
    """Declare every spec on ``node``; returns ``validate(specs, values, checks)`` of the
    values it got (overrides or defaults). Raises ParameterError (one line)."""
    specs = tuple(specs)
    raw = {}
    for spec in specs:
        default = None if spec.required else spec.default   # NOT_SET unless given
        try:
            value = node.declare_parameter(spec.name, default, descriptor(spec)).value
        except ParameterException:
            # rclpy's own range check refused the override: take the raw value without the
            # range (still read-only) so that spec.check says why, in one line
            value = node.declare_parameter(spec.name, default, ParameterDescriptor(
                description=spec.describe(), read_only=True, dynamic_typing=True)).value
            spec.check(value)
            raise ParameterError(f"{spec.name} = {value!r} [{spec.unit}]: refused, "
                                 f"allowed {spec.allowed()}") from None
        if value is not None:           # a required parameter not given stays missing
            raw[spec.name] = value
    return validate(specs, raw, checks)


# --- main() -------------------------------------------------------------------------------
def run_node(factory: Callable[[], Node], executor_class: type[Executor] = SingleThreadedExecutor,
             *, errors: tuple[type[BaseException], ...] = (),
             rclpy_signal_handlers: bool = True, args: list[str] | None = None) -> int:
    """Run one node until Ctrl-C or external shutdown; returns the process exit status.

    A ValueError (every configuration error of the workspace is one: ParameterError,
    ProfileError, LimitsError, CalibrationError, MissionError ...) or one of ``errors`` raised
    while the node is constructed is a configuration error: ``[<node>] configuration error:
    <one line>`` on stderr and status 2. A node with a ``run(executor) -> int`` method (work
    that ends) is run by it, and its result is the status; any other node spins. The node's
    ``destroy_node()`` is its clean-up (it is always called). ``rclpy_signal_handlers=False``
    for a node that handles SIGINT/SIGTERM itself (the recorder drains its queues first).
    """
    label = getattr(factory, "NODE_NAME", getattr(factory, "__name__", "node"))
    rclpy.init(args=sys.argv if args is None else args,
               signal_handler_options=(SignalHandlerOptions.ALL if rclpy_signal_handlers
                                       else SignalHandlerOptions.NO))
    node = None
    executor = executor_class()
    code = 0
    try:
        try:
            node = factory()
        except (ValueError, *errors) as exc:
            print(f"[{label}] configuration error: {_one_line(exc)}", file=sys.stderr,
                  flush=True)
            return CONFIGURATION_EXIT
        run = getattr(node, "run", None)
        if callable(run):
            code = int(run(executor) or 0)
        else:
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return code


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text


# --- stamps -------------------------------------------------------------------------------
def ns_to_stamp(t_ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    sec, nanosec = divmod(int(t_ns), NS_PER_S)
    return Time(sec=int(sec), nanosec=int(nanosec))


def s_to_stamp(t_s: float) -> Time:
    """builtin_interfaces/Time from seconds (rounded to the nanosecond)."""
    return ns_to_stamp(round(t_s * NS_PER_S))


def stamp_to_ns(stamp: Time) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def stamp_to_s(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# --- diagnostics --------------------------------------------------------------------------
def diagnostic_status(name: str, level: int | bytes, message: str,
                      values: Mapping[str, Any] | Iterable[tuple[str, Any]] = (),
                      hardware_id: str = "") -> DiagnosticStatus:
    """A DiagnosticStatus; ``level`` an int (0 OK, 1 WARN, 2 ERROR, 3 STALE) or the message's
    byte constant; every value is shown with ``str``."""
    items = values.items() if isinstance(values, Mapping) else values
    return DiagnosticStatus(level=level if isinstance(level, bytes) else bytes([level]),
                            name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=str(v)) for k, v in items])
