"""The launcher's own small rclpy node (it runs inside the launcher process, on a thread):
the supervisor's state on ``/diagnostics`` as the status ``vbs: supervisor`` (every
``period_s`` of wall time and at every death, restart or lifecycle step), and the lifecycle
transitions of managed nodes: after every (re)spawn of a node named in ``lifecycle_nodes``
it waits for the node's ``change_state`` service (lifecycle_msgs/srv/ChangeState) and takes
it through configure and activate. A node that offers no lifecycle services is reported
``unmanaged`` and left as it is.

    node = SupervisorNode(supervisor, namespace="/vbs", hardware_id="launcher run-1",
                          domain_id=None, use_sim_time=True, lifecycle_nodes={"driver"})
    ...  # supervisor.on_event = node.on_event
    node.close()
"""
from __future__ import annotations

import os
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from vbs_sim.nodes.common import diagnostic_status

from vbs_bringup.supervision import ERROR, Event, Supervisor
from vbs_sim import topics

STATUS_NAME = "vbs: supervisor"
DISCOVERY_TIMEOUT_S = 30.0   # [s, wall] for a respawned node to show its services
LIFECYCLE_GRACE_S = 3.0      # [s, wall] after its first services, for change_state to show
CALL_TIMEOUT_S = 20.0        # [s, wall] for one transition (configure opens the backend)
RETRY_S = 2.0                # [s, wall] an unanswered request is sent again after this


class SupervisorNode:
    """See the module doc. Thread-safe: ``on_event`` may be called from any thread."""

    def __init__(self, supervisor: Supervisor, namespace: str, hardware_id: str,
                 domain_id: int | None = None, use_sim_time: bool = False,
                 lifecycle_nodes: set[str] | frozenset[str] = frozenset(),
                 period_s: float = 1.0):
        self.supervisor = supervisor
        self.namespace = "/" + namespace.strip("/") if namespace.strip("/") else ""
        self.hardware_id = hardware_id
        self.lifecycle_nodes = set(lifecycle_nodes)
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            f"supervisor_{os.getpid()}", namespace=self.namespace or "/", context=self.context,
            parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)])
        self.diag_pub = self.node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._lock = threading.Lock()
        self.node.create_timer(period_s, self.publish,
                               clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="supervisor-node", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except (ExternalShutdownException, RuntimeError):
            pass

    # --- diagnostics ----------------------------------------------------------------------
    def publish(self) -> None:
        if self._closed.is_set():
            return
        level, message, values = self.supervisor.status()
        status = diagnostic_status(STATUS_NAME, level, message, values,
                                   hardware_id=self.hardware_id)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        with self._lock:
            try:
                self.diag_pub.publish(msg)
            except Exception:   # the context went down under us at shutdown
                pass

    def on_event(self, event: Event) -> None:
        self.publish()
        if event.what in ("started", "respawned") and event.node in self.lifecycle_nodes:
            child = self.supervisor.children[event.node]
            pid = child.proc.pid if child.proc else None
            threading.Thread(target=self._manage, args=(event.node, pid),
                             name=f"lifecycle-{event.node}", daemon=True).start()

    # --- lifecycle ------------------------------------------------------------------------
    def _alive(self, name: str, pid: int | None) -> bool:
        child = self.supervisor.children[name]
        return (not self._closed.is_set() and child.proc is not None
                and child.proc.pid == pid and child.proc.poll() is None)

    def _services(self, name: str) -> list[str]:
        try:
            return [n for n, _ in self.node.get_service_names_and_types_by_node(
                name, self.namespace or "/")]
        except Exception:   # not (yet) in the graph
            return []

    def _manage(self, name: str, pid: int | None) -> None:
        t0 = time.monotonic()
        seen_services_at = None
        service = f"{self.namespace}/{name}/change_state"
        while self._alive(name, pid):
            services = self._services(name)
            if service in services:
                break
            now = time.monotonic()
            if services and seen_services_at is None:
                seen_services_at = now
            if ((seen_services_at is not None and now - seen_services_at > LIFECYCLE_GRACE_S)
                    or now - t0 > DISCOVERY_TIMEOUT_S):
                self._set(name, pid, "unmanaged", f"{name} offers no lifecycle services: "
                          "not managed (it runs as it starts)")
                return
            time.sleep(0.1)
        else:
            return
        try:
            steps = self._bring_up(name, pid)
        except RuntimeError as exc:
            self._set(name, pid, f"failed: {exc}", f"{name}: lifecycle {exc}", ERROR)
            return
        if steps is not None:
            self._set(name, pid, "active", f"{name} {steps} in {time.monotonic() - t0:.1f} s")

    def _bring_up(self, name: str, pid: int | None) -> str | None:
        """Configure (if unconfigured) and activate; returns what was done. A request can
        reach the killed predecessor still in the DDS graph and stay unanswered: each call is
        repeated until the new process answers (get_state first, so no transition is asked
        twice)."""
        base = f"{self.namespace}/{name}"
        get = self.node.create_client(GetState, f"{base}/get_state")
        change = self.node.create_client(ChangeState, f"{base}/change_state")
        try:
            done = []
            refused = None
            for _ in range(6):
                state = self._call(get, GetState.Request(), name, pid).current_state
                if state.id == State.PRIMARY_STATE_ACTIVE:
                    return " and ".join(done) or "already active"
                if refused is not None and state.id == refused[0]:
                    raise RuntimeError(f"{refused[1]} failed (the node refused it; see its log)")
                transition = {State.PRIMARY_STATE_UNCONFIGURED: Transition.TRANSITION_CONFIGURE,
                              State.PRIMARY_STATE_INACTIVE: Transition.TRANSITION_ACTIVATE
                              }.get(state.id)
                if transition is None:
                    raise RuntimeError(f"in state {state.label!r}: cannot bring it up")
                label = ("configure" if transition == Transition.TRANSITION_CONFIGURE
                         else "activate")
                result = self._call(change, ChangeState.Request(
                    transition=Transition(id=transition)), name, pid)
                if result.success:
                    done.append(label + "d")
                    refused = None
                else:   # refused, or asked twice: the state says which
                    refused = (state.id, label)
            raise RuntimeError("did not reach active")
        finally:
            self.node.destroy_client(get)
            self.node.destroy_client(change)

    def _call(self, client, request, name: str, pid: int | None):
        deadline = time.monotonic() + CALL_TIMEOUT_S
        while True:
            while not client.service_is_ready():
                if not self._alive(name, pid) or time.monotonic() > deadline:
                    raise RuntimeError(f"{client.srv_name} not available")
                time.sleep(0.05)
            future = client.call_async(request)
            retry_at = time.monotonic() + RETRY_S
            while not future.done() and time.monotonic() < retry_at:
                if not self._alive(name, pid) or time.monotonic() > deadline:
                    future.cancel()
                    raise RuntimeError(f"{client.srv_name}: no answer")
                time.sleep(0.02)
            if future.done():
                return future.result()
            future.cancel()

    def _set(self, name: str, pid: int | None, managed: str, text: str, level: int = 0) -> None:
        if self._alive(name, pid):
            self.supervisor.children[name].managed = managed
            self.supervisor.note(name, "lifecycle", text, level)

    def deactivate(self, timeout_s: float = 3.0) -> None:
        """On the way out: every active managed node deactivated (it holds safe) before the
        processes are stopped; best effort, each within timeout_s."""
        for name, child in self.supervisor.children.items():
            if child.managed != "active" or child.proc is None or child.proc.poll() is not None:
                continue
            client = self.node.create_client(ChangeState, f"{self.namespace}/{name}/change_state")
            try:
                if client.wait_for_service(timeout_sec=timeout_s):
                    future = client.call_async(ChangeState.Request(
                        transition=Transition(id=Transition.TRANSITION_DEACTIVATE)))
                    deadline = time.monotonic() + timeout_s
                    while not future.done() and time.monotonic() < deadline:
                        time.sleep(0.02)
                    ok = future.done() and future.result().success
                    self.supervisor.note(name, "lifecycle", f"{name} deactivated (holds safe)"
                                         if ok else f"{name}: deactivate not confirmed")
            finally:
                self.node.destroy_client(client)

    # --- end ------------------------------------------------------------------------------
    def close(self) -> None:
        self.publish()
        self._closed.set()
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5.0)
