"""Shared fixtures: an isolated ROS domain for the whole run, and node processes that
are always stopped by the test that started them."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable


def _isolate_ros_traffic() -> None:
    # One ROS domain per test run, traffic kept on this host (see scripts/run_tests.sh).
    os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


_isolate_ros_traffic()


class NodeProcess:
    """A node (or any command) in its own process group, its output kept in a log file."""

    def __init__(self, args: list[str], log_path: Path, env: dict | None = None):
        self.args = args
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.proc = subprocess.Popen(
            args, stdout=self._log, stderr=subprocess.STDOUT, cwd=ROOT,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
            start_new_session=True,
        )

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_for_output(self, text: str, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.alive():
                return text in self.output()
            time.sleep(0.05)
        return False

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT the process group, then SIGKILL whatever is left."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
                self.proc.wait(timeout=timeout_s)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def start_process(tmp_path):
    """start_process(args, name=..., env=...) -> NodeProcess; all stopped at teardown."""
    started: list[NodeProcess] = []

    def _start(args: list[str], name: str | None = None, env: dict | None = None) -> NodeProcess:
        name = name or Path(args[1] if args[0] == PYTHON else args[0]).stem
        p = NodeProcess(args, tmp_path / f"{name}-{len(started)}.log", env)
        started.append(p)
        return p

    yield _start
    for p in reversed(started):
        p.stop()


@pytest.fixture
def start_python(start_process):
    """start_python('-m', 'module', ...) runs the venv's interpreter."""

    def _start(*args: str, name: str | None = None, env: dict | None = None) -> NodeProcess:
        return start_process([PYTHON, *args], name=name or args[-1].split(".")[-1], env=env)

    return _start


class RosHarness:
    """An rclpy node inside the test process, spun by a background thread.

    ``wait_for(predicate, timeout_s)`` polls a condition while the executor delivers
    messages; ``collect(type, topic)`` returns a list that fills with received messages.
    """

    def __init__(self, name: str = "test_harness"):
        import threading

        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        from rclpy.executors import ExternalShutdownException

        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def collect(self, msg_type, topic: str, qos=10) -> list:
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    @staticmethod
    def wait_for(predicate, timeout_s: float = 10.0, period_s: float = 0.02) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(period_s)
        return bool(predicate())

    def close(self):
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=5.0)      # spin has returned: nothing uses the node now
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def ros():
    """A RosHarness for one test, shut down afterwards."""
    harness = RosHarness()
    yield harness
    harness.close()
