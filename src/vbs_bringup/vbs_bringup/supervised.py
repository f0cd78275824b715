"""The launcher's running graph: its node processes under supervision (vbs_bringup.supervision:
the policy per node, respawn with backoff), every death and restart in the run log
(``logs/supervisor.log`` and the terminal) and on ``/diagnostics`` (the ``vbs: supervisor``
status of nodes/supervisor_node.py, a small rclpy node in the launcher's own process, which
also configures and activates lifecycle nodes after every (re)spawn), Ctrl-C / SIGTERM
handling, and the clean shutdown: active lifecycle nodes deactivated (they hold safe), every
node but the recorder stopped (SIGINT, then SIGKILL after a grace time), then the recorder
so it sees the end; a bag a killed recorder left
unrepaired is repaired last.
"""
from __future__ import annotations

import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

from vbs_bringup.bag.repair import bag_is_complete
from vbs_bringup.bag.writer import repair_bag
from vbs_bringup.nodes.supervisor_node import SupervisorNode
from vbs_bringup.processes import Output, spawn, stop
from vbs_bringup.supervision import DEFAULT_POLICY, POLICIES, Event, Policy, Supervisor

LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR"}


class SupervisedGraph:
    """``specs``: objects with ``name``, ``lifecycle`` and ``command(namespace, params_file,
    extra_params)`` (vbs_bringup.launcher.NodeSpec)."""

    def __init__(self, specs: list, namespace: str, params_file: Path, log_dir: Path,
                 env: dict[str, str], *, hardware_id: str = "launcher",
                 use_sim_time: bool = False, domain_id: int | None = None,
                 bag_dir: Path | None = None, policies: dict[str, Policy] | None = None):
        self.specs = {s.name: s for s in specs}
        self.namespace = namespace
        self.params_file = params_file
        self.env = env
        self.bag_dir = bag_dir
        self.hardware_id = hardware_id
        self.use_sim_time = use_sim_time
        self.domain_id = domain_id
        policies = policies or POLICIES
        self.policies = {n: policies.get(n, DEFAULT_POLICY) for n in self.specs}
        log_dir.mkdir(parents=True, exist_ok=True)
        self.output = Output(log_dir)
        self._run_log = open(log_dir / "supervisor.log", "a", buffering=1)  # closed in shutdown
        self._log_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self.supervisor: Supervisor | None = None
        self.ros: SupervisorNode | None = None
        self.stop_reason = ""
        self._stop_event = threading.Event()
        self._hurry = False

    # --- signals --------------------------------------------------------------------------
    def install_signal_handlers(self) -> None:
        """Ctrl-C / SIGTERM stop the run; a second one during shutdown kills the nodes at
        once. The handlers stay for the launcher's life, so no signal can kill it while its
        nodes still run (they also die with it: processes._die_with_parent)."""
        def on_signal(signum, _frame):
            if self._stop_event.is_set():
                self._hurry = True
            self.stop_reason = self.stop_reason or signal.Signals(signum).name
            self._stop_event.set()

        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, on_signal)

    # --- start and watch ------------------------------------------------------------------
    def _spawn(self, name: str, respawn: bool) -> subprocess.Popen:
        extra = self.policies[name].respawn_params if respawn else ()
        proc = spawn(self.specs[name].command(self.namespace, self.params_file, extra),
                     self.env)
        header = (f"---- {time.strftime('%H:%M:%S')} {'respawned' if respawn else 'started'}"
                  f" (pid {proc.pid}) ----\n")
        self._threads.append(self.output.pump(name, proc, header))
        return proc

    def _on_event(self, event: Event) -> None:
        with self._log_lock:
            self._run_log.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} +{event.t_s:8.2f} s "
                                f"{LEVEL_NAMES[event.level]:5s} {event.node}: {event.what}: "
                                f"{event.text}\n")
        self.output.say(event.text)
        if self.ros is not None:
            self.ros.on_event(event)

    def start(self, on_event: Callable[[Event], None] | None = None) -> None:
        def hear(event: Event) -> None:
            self._on_event(event)
            if on_event is not None:
                on_event(event)

        self.supervisor = Supervisor(self.policies, self._spawn, on_event=hear)
        self.ros = SupervisorNode(self.supervisor, self.namespace, self.hardware_id,
                                  domain_id=self.domain_id, use_sim_time=self.use_sim_time,
                                  lifecycle_nodes={n for n, s in self.specs.items()
                                                   if getattr(s, "lifecycle", False)})
        self.supervisor.start_all()

    def watch(self) -> int:
        """Block until the run ends: the mission finished (its exit code), the plant died
        (1), or Ctrl-C / SIGTERM (130)."""
        assert self.supervisor is not None
        while not self._stop_event.wait(0.1):
            end = self.supervisor.poll()
            if end is not None:
                self.stop_reason = end.reason
                self._stop_event.set()
                return end.code
        return 130

    # --- stop -----------------------------------------------------------------------------
    def shutdown(self) -> None:
        """SIGINT everything but the recorder, then the recorder, so it sees the end."""
        assert self.supervisor is not None
        self.supervisor.stopping = True
        self.output.say(f"shutting down: {self.stop_reason or 'done'}")
        if self.ros is not None and not self._hurry:
            self.ros.deactivate()       # lifecycle nodes hold safe before they are stopped
        running = self.supervisor.running()
        hurry = lambda: self._hurry  # noqa: E731
        stop({n: p for n, p in running.items() if n != "recorder"}, self.output.say, hurry)
        stop({n: p for n, p in running.items() if n == "recorder"}, self.output.say, hurry)
        if self.ros is not None:
            self.ros.close()
            self.ros = None
        for t in self._threads:
            t.join(timeout=2.0)
        if self.bag_dir is not None and "recorder" in self.specs and self.bag_dir.exists() \
                and not bag_is_complete(self.bag_dir):
            scan = repair_bag(self.bag_dir)
            for report in scan.repairs:
                self.output.say(f"bag: {report.describe()}")
            self.output.say(f"bag: metadata.yaml lists {len(scan.files)} file(s)")
        self._run_log.close()
