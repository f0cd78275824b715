"""The launcher's child processes: start one (its own session, SIGTERM when the launcher
dies), stream its output with a prefix into the terminal and its log file, stop it (SIGINT,
then SIGKILL after a grace time). No ROS here.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

COLORS = {"recorder": 35, "plant": 36, "driver": 33, "depth_controller": 32, "mission": 34,
          "emulator": 31, "foxglove": 94}
SHUTDOWN_GRACE_S = 8.0   # [s] after SIGINT before SIGKILL
PR_SET_PDEATHSIG = 1
try:   # loaded before any fork: the child of a threaded launcher must not dlopen
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:
    _LIBC = None


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM if the launcher dies (Linux prctl), so a
    killed launcher never leaves nodes running."""
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class Output:
    """Where the children's output goes: the terminal (one prefixed line at a time) and
    ``<log_dir>/<name>.log``; ``say`` writes the launcher's own lines."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self._lock = threading.Lock()
        self._tty = sys.stdout.isatty()

    def say(self, text: str) -> None:
        with self._lock:
            print(f"[launch] {text}", flush=True)

    def pump(self, name: str, proc: subprocess.Popen, header: str) -> threading.Thread:
        color = COLORS.get(name, 37)
        prefix = f"\033[{color}m[{name}]\033[0m " if self._tty else f"[{name}] "

        def run() -> None:
            with open(self.log_dir / f"{name}.log", "ab") as log:
                log.write(header.encode())
                for line in iter(proc.stdout.readline, b""):
                    log.write(line)
                    log.flush()
                    with self._lock:
                        sys.stdout.write(prefix + line.decode(errors="replace"))
                        sys.stdout.flush()

        thread = threading.Thread(target=run, name=f"output-{name}", daemon=True)
        thread.start()
        return thread


def spawn(cmd: list[str], env: dict[str, str]) -> subprocess.Popen:
    """Start a child in its own session (a signal to its group reaches all it started)."""
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True, preexec_fn=_die_with_parent)


def signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


def stop(procs: dict[str, subprocess.Popen], say, hurry=lambda: False,
         grace_s: float = SHUTDOWN_GRACE_S) -> None:
    """SIGINT every running one, wait up to grace_s (less when ``hurry()``), SIGKILL the rest."""
    for proc in procs.values():
        if proc.poll() is None:
            signal_group(proc, signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for name, proc in procs.items():
        while proc.poll() is None and not hurry() and time.monotonic() < deadline:
            time.sleep(0.05)
        if proc.poll() is None:
            say(f"{name} did not stop on SIGINT: killing it")
            signal_group(proc, signal.SIGKILL)
            proc.wait()


def pids_with(marker: str, node: str | None = None) -> list[int]:
    """The processes of this host whose command line contains ``marker`` (a run's
    params.yaml marks its nodes) and, with ``node``, the remap ``__node:=<node>``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if marker in cmd and (node is None or f"__node:={node}" in cmd):
            found.append(int(entry.name))
    return found
