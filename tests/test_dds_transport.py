"""The launcher keeps its processes off Fast DDS's shared memory (issue 10): a node killed with
SIGKILL under Fast DDS's default transports leaves its segments and port locks in /dev/shm
(what later participants trip over: "[RTPS_TRANSPORT_SHM Error] Failed init_port ...:
open_and_lock_file failed"; bench/shm_kill_repro.py); with the launcher's default UDP
profile a node opens nothing there, and it still talks to a process with shared memory."""
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from vbs_bringup.dds_transport import (
    RANGE_VAR,
    UDP_LOCALHOST_PROFILE,
    UDP_PROFILE,
    transport_env,
)
from vbs_bringup.processes import pids_with

from vbs_sim import topics


def test_the_transport_choice_follows_the_discovery_range_and_respects_the_user():
    assert transport_env("udp", {RANGE_VAR: "LOCALHOST"}) == {
        "FASTRTPS_DEFAULT_PROFILES_FILE": str(UDP_LOCALHOST_PROFILE), RANGE_VAR: "SUBNET"}
    assert transport_env("udp", {}) == {"FASTRTPS_DEFAULT_PROFILES_FILE": str(UDP_PROFILE)}
    assert transport_env("shm", {RANGE_VAR: "LOCALHOST"}) == {}
    assert transport_env("udp", {"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}) == {}
    assert UDP_PROFILE.is_file() and UDP_LOCALHOST_PROFILE.is_file()
    with pytest.raises(ValueError, match="allowed udp, shm"):
        transport_env("tcp", {})


def _dds_shm_files(pid: int) -> set[str]:
    out = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("/dev/shm/fastrtps_"):
                out.add(target)
    except OSError:
        pass
    return out


@pytest.mark.ros
@pytest.mark.long
@pytest.mark.parametrize("transport", ["shm", "udp"])
def test_a_killed_node_leaves_shared_memory_behind_only_with_fast_dds_defaults(
        start_process, tmp_path, ros, transport):
    from vbs_interfaces.msg import VehicleState

    states = ros.collect(VehicleState, f"{topics.DEFAULT_NAMESPACE}/{topics.PLANT_STATE}")
    launcher = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--real-time",
                              "--nodes", "plant,driver", "--runs-dir", str(tmp_path),
                              "--run-name", transport, "--no-summary", "--dds-transport",
                              transport], name=f"launch-{transport}")
    assert launcher.wait_for_output("driver ready", 60), launcher.output()
    marker = str(tmp_path / transport / "params.yaml")
    driver = pids_with(marker, "driver")
    assert driver, launcher.output()
    deadline = time.monotonic() + 20
    files: set[str] = set()
    while time.monotonic() < deadline:      # the participant opens its files as it starts
        files = set().union(*(_dds_shm_files(p) for p in driver))
        if files or transport == "udp":
            break
        time.sleep(0.2)
    time.sleep(2.0 if transport == "udp" else 0.0)
    files = set().union(*(_dds_shm_files(p) for p in driver))
    # the test process (shared memory, LOCALHOST range) hears the plant either way
    assert ros.wait_for(lambda: len(states) > 5, 20), "no plant/state from the graph"
    for pid in driver:
        os.kill(pid, signal.SIGKILL)
    time.sleep(1.0)
    stale = {f for f in files if Path(f).exists()}
    if transport == "shm":
        assert any("_port" in f for f in stale), (
            f"Fast DDS's shared memory: the killed driver's port locks stay: {sorted(files)}")
    else:
        assert files == set(), f"the UDP profile opens nothing in /dev/shm: {sorted(files)}"
    assert launcher.wait_for_output("respawned driver", 30), launcher.output()
