"""Reproduce Fast DDS's shared-memory errors after killed processes (issue 10), and show the
launcher's transport choice keeps the logs clean.

The plant runs alone (free-running sim time, the water); a vehicle-computer launcher
(recorder, driver, depth_controller, mission) is started and, at a random moment 1-7 s
later, killed as a power loss would (launcher frozen, every node SIGKILLed, the launcher
SIGKILLed), ``--cycles`` times. Counted: the ``RTPS_TRANSPORT_SHM`` error lines in all logs,
and the Fast DDS files in /dev/shm the killed nodes had open that are still there afterwards.

    .venv/bin/python bench/shm_kill_repro.py --transport shm --cycles 20 --domain 188
    .venv/bin/python bench/shm_kill_repro.py --transport udp --cycles 20 --domain 188
"""
from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from vbs_bringup.processes import pids_with

SHM = Path("/dev/shm")


def _shm_files(pid: int) -> set[Path]:
    files = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            target = os.readlink(fd)
            if target.startswith(str(SHM / "fastrtps_")):
                files.add(Path(target))
    except OSError:
        pass
    return files


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--transport", choices=["udp", "shm"], default="shm")
    ap.add_argument("--cycles", type=int, default=20)
    ap.add_argument("--domain", type=int, default=188)
    ap.add_argument("--out", default="/tmp/shm_kill_repro")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    out = Path(a.out) / a.transport
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    env = {k: v for k, v in os.environ.items() if k != "FASTDDS_BUILTIN_TRANSPORTS"}
    env.update(ROS_DOMAIN_ID=str(a.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    launch = [sys.executable, "-m", "vbs_bringup.launcher", "--runs-dir", str(out),
              "--no-summary", "--dds-transport", a.transport]
    with open(out / "water.log", "wb") as log:
        water = subprocess.Popen([*launch, "--run-name", "water", "--nodes", "plant",
                                  "--sim-time", "-p", "plant.lockstep:=false",
                                  "-p", "plant.real_time_factor:=5.0"],
                                 stdout=log, stderr=subprocess.STDOUT, env=env)
        time.sleep(5.0)
        opened: set[Path] = set()
        for i in range(a.cycles):
            with open(out / f"v{i}.log", "wb") as vlog:
                v = subprocess.Popen([*launch, "--run-name", f"v{i}", "--sim-time", "--nodes",
                                      "recorder,driver,depth_controller,mission"],
                                     stdout=vlog, stderr=subprocess.STDOUT, env=env)
                time.sleep(rng.uniform(1.0, 7.0))
                v.send_signal(signal.SIGSTOP)
                nodes = pids_with(str(out / f"v{i}" / "params.yaml"))
                for pid in nodes:
                    opened |= _shm_files(pid)
                    os.kill(pid, signal.SIGKILL)
                v.kill()
                v.wait()
        time.sleep(3.0)
        water.send_signal(signal.SIGINT)
        water.wait(timeout=30)
    errors = sum(p.read_text(errors="replace").count("RTPS_TRANSPORT_SHM")
                 for p in out.rglob("*.log"))
    stale = [p for p in opened if p.exists()]
    print(f"transport {a.transport}: {a.cycles} vehicle computers killed; "
          f"{errors} RTPS_TRANSPORT_SHM error lines in the logs; the killed nodes had "
          f"{len(opened)} Fast DDS /dev/shm files open, {len(stale)} still there")
    return 0


if __name__ == "__main__":
    sys.exit(main())
