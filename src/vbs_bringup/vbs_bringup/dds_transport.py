"""Which Fast DDS transports the launcher's processes use (issue 10: clean logs after kills).

Fast DDS's default is shared memory plus UDP. A process killed with SIGKILL leaves its
shared-memory segments and port locks in /dev/shm; the shared-memory ports (7000 and up)
are shared by every domain on the host, and later participants log
``[RTPS_TRANSPORT_SHM Error] Failed init_port fastrtps_port7002: open_and_lock_file failed``
(bench/shm_kill_repro.py reproduces it). A supervised graph kills and respawns processes, so
by default (``udp``) its processes get a profile without shared memory (``config/
fastdds_udp*.xml`` as ``FASTRTPS_DEFAULT_PROFILES_FILE``). rmw_fastrtps adds a shared-memory
transport of its own for ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so that range becomes
``SUBNET`` with a UDP transport bound to the loopback interface: the same reach, this host
only. Processes with and without shared memory talk to each other over UDP. ``shm`` leaves
the environment as it is; so does a profiles file the user set. No ROS here.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

CONFIG_DIR = Path(__file__).parent / "config"
UDP_PROFILE = CONFIG_DIR / "fastdds_udp.xml"
UDP_LOCALHOST_PROFILE = CONFIG_DIR / "fastdds_udp_localhost.xml"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
TRANSPORTS = ("udp", "shm")


def transport_env(transport: str, env: Mapping[str, str]) -> dict[str, str]:
    """The variables to set for the launcher's processes (empty: leave ``env`` as it is)."""
    if transport not in TRANSPORTS:
        raise ValueError(f"dds transport {transport!r}: allowed {', '.join(TRANSPORTS)}")
    if transport == "shm" or any(env.get(v) for v in PROFILE_VARS):
        return {}
    if env.get(RANGE_VAR, "").upper() == "LOCALHOST":
        return {PROFILE_VARS[0]: str(UDP_LOCALHOST_PROFILE), RANGE_VAR: "SUBNET"}
    return {PROFILE_VARS[0]: str(UDP_PROFILE)}
