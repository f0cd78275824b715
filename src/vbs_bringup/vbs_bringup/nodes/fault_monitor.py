"""The fault matrix's eyes (an rclpy node inside the matrix tool's process, on a thread): the
plant's true state (``plant/state``), the controller's status, the vehicle launcher's
``vbs: supervisor`` diagnostics, the driver's failsafe reason and the Uno's autonomy state;
and the plant's ``inject_fault`` service for drills by hand.

    monitor = FaultMonitor("/vbs", domain_id=181)
    monitor.latest()          # (sim time [s], true depth [m]) or None
    monitor.close()
"""
from __future__ import annotations

import threading

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from vbs_sim.nodes.common import stamp_to_s

from vbs_interfaces.msg import ActuatorState, ControllerStatus, UnoTelemetry, VehicleState
from vbs_interfaces.srv import InjectFault
from vbs_sim import topics

SUPERVISOR_STATUS = "vbs: supervisor"


class FaultMonitor:
    def __init__(self, namespace: str, domain_id: int | None = None):
        ns = "/" + namespace.strip("/")
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("fault_matrix", context=self.context)
        self._lock = threading.Lock()
        self.states: list[tuple[float, float]] = []           # (t, true depth)
        self.drop_weight: tuple[float, float] | None = None    # (t, true depth) of the release
        self.drop_reason = ""                                  # the driver's reason
        self.status: list[tuple[float, float, int]] = []      # (t, reference depth, mode)
        self.supervisors: dict[str, list[tuple[float, dict[str, str]]]] = {}
        self.failsafes: list[tuple[float, str]] = []          # (t, reason) on changes
        self.autonomy: list[tuple[float, int]] = []           # (t, Uno autonomy) on changes
        n = self.node
        n.create_subscription(VehicleState, f"{ns}/{topics.PLANT_STATE}", self._on_state, 50)
        n.create_subscription(ControllerStatus, f"{ns}/{topics.CONTROLLER_STATUS}",
                              self._on_status, 50)
        n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, 50)
        n.create_subscription(ActuatorState, f"{ns}/{topics.ACTUATOR_STATE}", self._on_act, 50)
        n.create_subscription(UnoTelemetry, f"{ns}/{topics.UNO_TELEMETRY}", self._on_uno, 50)
        self.inject_client = n.create_client(InjectFault, f"{ns}/inject_fault")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self._thread = threading.Thread(target=self._spin, name="fault-monitor", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except (ExternalShutdownException, RuntimeError):
            pass

    def _on_state(self, msg: VehicleState) -> None:
        with self._lock:
            self.states.append((stamp_to_s(msg.header.stamp), msg.depth_m))
            if msg.drop_weight_released and self.drop_weight is None:
                self.drop_weight = (stamp_to_s(msg.header.stamp), msg.depth_m)

    def _on_status(self, msg: ControllerStatus) -> None:
        with self._lock:
            self.status.append((stamp_to_s(msg.header.stamp), msg.reference_depth_m, msg.mode))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        t = stamp_to_s(msg.header.stamp)
        for s in msg.status:
            if s.name == SUPERVISOR_STATUS:
                with self._lock:
                    self.supervisors.setdefault(s.hardware_id, []).append(
                        (t, {kv.key: kv.value for kv in s.values}))

    def _on_act(self, msg: ActuatorState) -> None:
        reason = msg.failsafe_reason
        with self._lock:
            if msg.drop_weight_reason and not self.drop_reason:
                self.drop_reason = msg.drop_weight_reason
            if not self.failsafes or self.failsafes[-1][1] != reason:
                self.failsafes.append((stamp_to_s(msg.header.stamp), reason))

    def _on_uno(self, msg: UnoTelemetry) -> None:
        with self._lock:
            if not self.autonomy or self.autonomy[-1][1] != msg.autonomy_state:
                self.autonomy.append((stamp_to_s(msg.header.stamp), msg.autonomy_state))

    def latest(self) -> tuple[float, float] | None:
        with self._lock:
            return self.states[-1] if self.states else None

    def snapshot(self) -> dict:
        with self._lock:
            return {"states": list(self.states), "status": list(self.status),
                    "supervisors": {k: list(v) for k, v in self.supervisors.items()},
                    "failsafes": list(self.failsafes), "autonomy": list(self.autonomy),
                    "drop_weight": self.drop_weight, "drop_reason": self.drop_reason}

    def inject(self, kind: int, value: float = 0.0, duration_s: float = 0.0,
               timeout_s: float = 5.0) -> tuple[bool, str]:
        """Call the plant's inject_fault (kind: InjectFault.Request.KIND_*)."""
        if not self.inject_client.wait_for_service(timeout_sec=timeout_s):
            return False, "inject_fault not available"
        future = self.inject_client.call_async(InjectFault.Request(
            kind=kind, value=value, duration_s=duration_s))
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s):
            return False, "inject_fault: no answer"
        r = future.result()
        return r.success, r.message

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5.0)
