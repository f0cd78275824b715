"""The supervised graph (issue 10): the policy per node (respawn with backoff, the plant's
death ends the run, the mission's exit is the run's end, a refused configuration is not
respawned), and, over real processes, lifecycle nodes configured and activated after every
(re)spawn with every step on /diagnostics (status ``vbs: supervisor``)."""
import json
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from vbs_bringup.processes import pids_with
from vbs_bringup.supervised import SupervisedGraph
from vbs_bringup.supervision import (
    END_RUN,
    ERROR,
    OK,
    POLICIES,
    RESPAWN,
    WARN,
    Policy,
    Supervisor,
)

ROOT = Path(__file__).resolve().parents[1]


class FakeProc:
    pids = iter(range(1000, 100000))

    def __init__(self):
        self.pid = next(self.pids)
        self.code = None

    def poll(self):
        return self.code


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _supervisor(policies):
    clock = FakeClock()
    procs: dict[str, list[FakeProc]] = {}

    def start(name, respawn):
        p = FakeProc()
        procs.setdefault(name, []).append(p)
        return p

    sup = Supervisor(policies, start, clock=clock)
    sup.start_all()
    return sup, procs, clock


def test_a_dead_driver_is_respawned_with_doubling_backoff_reset_by_a_stable_run():
    sup, procs, clock = _supervisor({"driver": POLICIES["driver"]})
    p = POLICIES["driver"]
    delays = []
    for _ in range(6):
        procs["driver"][-1].code = -9
        clock.t += 1.0
        assert sup.poll() is None
        child = sup.children["driver"]
        delays.append(child.next_start_at - clock.t)
        level, message, _ = sup.status()
        assert level == ERROR and "driver waiting (killed by SIGKILL)" in message
        clock.t = child.next_start_at
        assert sup.poll() is None and child.state == "running"
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0]
    assert len(procs["driver"]) == 7 and sup.children["driver"].restarts == 6
    clock.t += p.stable_s                       # a stable run: back to the first delay
    procs["driver"][-1].code = 1
    sup.poll()
    assert sup.children["driver"].next_start_at - clock.t == p.backoff_initial_s
    died = [e for e in sup.events if e.what == "died"]
    assert died[0].text.startswith("driver died (killed by SIGKILL) after 1.0 s: respawn in 0.5")
    assert died[-1].text.startswith("driver died (exit 1)")


def test_the_plant_dying_ends_the_run_and_the_mission_ending_is_its_result():
    sup, procs, clock = _supervisor({"plant": POLICIES["plant"],
                                     "mission": POLICIES["mission"]})
    procs["mission"][-1].code = -9           # killed: a death, respawned
    assert sup.poll() is None
    clock.t += 1.0
    sup.poll()
    assert len(procs["mission"]) == 2
    procs["mission"][-1].code = 1            # a leg failed: the run's end, not a death
    end = sup.poll()
    assert end.code == 1 and end.reason == "mission finished (exit 1)"
    sup, procs, clock = _supervisor({"plant": POLICIES["plant"]})
    procs["plant"][-1].code = -9
    end = sup.poll()
    assert end.code == 1 and end.reason == "plant died (killed by SIGKILL)"


def test_a_refused_configuration_is_not_respawned_and_recorder_trouble_is_a_warning():
    sup, procs, clock = _supervisor({"recorder": POLICIES["recorder"],
                                     "depth_controller": POLICIES["depth_controller"]})
    procs["recorder"][-1].code = -9
    sup.poll()
    assert sup.status()[0] == WARN, "the recorder only records: WARN, not ERROR"
    clock.t += 10
    sup.poll()
    assert sup.status()[0] == OK
    assert sup.children["recorder"].restarts == 1
    procs["depth_controller"][-1].code = 2
    sup.poll()
    clock.t += 100
    sup.poll()
    assert len(procs["depth_controller"]) == 1
    level, message, values = sup.status()
    assert level == ERROR and "depth_controller gave up (exit 2)" in message
    assert ("recorder.restarts", "1") in values
    sup.stopping = True
    procs["recorder"][-1].code = 0           # shutting down: nothing is respawned
    clock.t += 100
    assert sup.poll() is None and len(procs["recorder"]) == 2


def test_a_policy_is_checked():
    with pytest.raises(ValueError, match="on_death"):
        Policy("restart")
    with pytest.raises(ValueError, match="backoff"):
        Policy(RESPAWN, backoff_initial_s=2.0, backoff_max_s=1.0)
    assert {p.on_death for p in POLICIES.values()} == {RESPAWN, END_RUN}


# --- lifecycle over real processes --------------------------------------------------------
@dataclass
class PeerSpec:
    name: str
    lifecycle: bool = True
    extra: tuple[str, ...] = ()

    def command(self, namespace, params_file, extra_params=()):
        return [sys.executable, str(ROOT / "tests/peers/lifecycle_peer.py"), *self.extra,
                "--ros-args", "-r", f"__ns:={namespace}", "-r", f"__node:={self.name}"]


def _graph(tmp_path, spec, namespace):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return SupervisedGraph([spec], namespace, tmp_path / "params.yaml", tmp_path / "logs", env,
                           hardware_id="launcher test",
                           policies={spec.name: Policy(RESPAWN, backoff_initial_s=0.2)})


def _supervisor_status(msgs, key):
    for m in reversed(msgs):
        for s in m.status:
            if s.name == "vbs: supervisor":
                values = {kv.key: kv.value for kv in s.values}
                if key in values:
                    return s, values
    return None, {}


@pytest.mark.ros
def test_a_lifecycle_node_is_configured_and_activated_after_every_spawn(tmp_path, ros):
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String

    ns = f"/lc{os.getpid()}"
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    beats = ros.collect(String, f"{ns}/heartbeat")
    graph = _graph(tmp_path, PeerSpec("peer"), ns)
    graph.start()
    try:
        sup = graph.supervisor
        assert ros.wait_for(lambda: sup.children["peer"].managed == "active", 40), sup.events
        assert ros.wait_for(lambda: len(beats) > 3, 10), "active: it publishes"
        first_pid = sup.children["peer"].proc.pid
        os.kill(first_pid, signal.SIGKILL)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (
                sup.children["peer"].restarts == 1 and sup.children["peer"].managed == "active"):
            sup.poll()
            time.sleep(0.05)
        assert sup.children["peer"].managed == "active", sup.events
        steps = [e.text for e in sup.events if e.what == "lifecycle"]
        assert len(steps) == 2 and all("configured and activated" in t for t in steps), steps
        assert ros.wait_for(lambda: _supervisor_status(diags, "peer.lifecycle")[1].get(
            "peer.restarts") == "1", 10)
        status, values = _supervisor_status(diags, "peer.lifecycle")
        assert status.level == bytes([OK]) and status.hardware_id == "launcher test"
        assert values["peer.lifecycle"] == "active" and values["peer"] == "running"
        assert values["peer.last_exit"] == "killed by SIGKILL"
    finally:
        graph.shutdown()
    log = (tmp_path / "logs" / "supervisor.log").read_text()
    assert "peer died (killed by SIGKILL)" in log and "respawned peer" in log
    assert (tmp_path / "logs" / "peer.log").read_text().count("peer activated") == 2


@pytest.mark.ros
def test_a_refused_activation_is_an_error_on_diagnostics(tmp_path, ros):
    from diagnostic_msgs.msg import DiagnosticArray

    ns = f"/lcr{os.getpid()}"
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    graph = _graph(tmp_path, PeerSpec("peer", extra=("--refuse-activate",)), ns)
    graph.start()
    try:
        sup = graph.supervisor
        assert ros.wait_for(lambda: sup.children["peer"].managed.startswith("failed"), 40)
        assert ros.wait_for(lambda: _supervisor_status(diags, "peer.lifecycle")[0] is not None
                            and _supervisor_status(diags, "peer.lifecycle")[0].level
                            == bytes([ERROR]), 10)
        status, values = _supervisor_status(diags, "peer.lifecycle")
        assert "activate failed" in status.message and "activate failed" in values["peer.lifecycle"]
    finally:
        graph.shutdown()


# short_test's three legs (a dive, a deeper dive, the surface), shallower and with shorter
# holds: a leg to kill in (leg 2) between a leg before and a leg after (~55 s of simulated
# time, not short_test's ~90 s)
KILL_MISSION = """name: kill_test
description: dive to 3 m, hold 3 s, dive to 6 m, hold 3 s, surface
tolerance_m: 0.5
leg_timeout_s: 300.0
legs:
  - {depth_m: 3.0, hold_s: 3.0}
  - {depth_m: 6.0, hold_s: 3.0}
  - {depth_m: 0.0, hold_s: 0.0}
"""


def _kill_in_leg_2(start_process, tmp_path, run: str, node: str, *extra: str):
    """KILL_MISSION under the launcher (``extra`` launcher arguments); ``node`` SIGKILLed
    once leg 2 starts; waits for the run to end with exit 0. Returns (launcher output,
    mission.json legs)."""
    mission = tmp_path / "kill_test.yaml"
    mission.write_text(KILL_MISSION)
    launcher = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--mission",
                              str(mission), "--sim-time", "--runs-dir", str(tmp_path),
                              "--run-name", run, "--no-summary", *extra],
                             name=f"launch-{run}")
    assert launcher.wait_for_output("leg 2/3", 120), launcher.output()[-3000:]
    for pid in pids_with(str(tmp_path / run / "params.yaml"), node):
        os.kill(pid, signal.SIGKILL)
    assert launcher.proc.wait(timeout=300) == 0, launcher.output()[-3000:]
    legs = json.loads((tmp_path / run / "mission.json").read_text())["legs"]
    return launcher.output(), legs


@pytest.mark.ros
@pytest.mark.slow
def test_a_killed_mission_resumes_its_leg_and_the_run_ends_cleanly(start_process, tmp_path):
    """The mission dies mid-run (SIGKILL): vehicle control goes on, the mission is respawned
    and resumes at the leg it ran from its state file, and the run ends as usual."""
    out, legs = _kill_in_leg_2(start_process, tmp_path, "m", "mission")
    assert "mission died (killed by SIGKILL)" in out and "respawned mission" in out
    assert "resuming mission 'kill_test' at leg 2/3" in out
    for node in ("driver", "depth_controller", "plant", "recorder"):
        assert f"{node} died" not in out, f"{node} must not be touched by the mission's death"
    assert [leg["leg"] for leg in legs] == [1, 2, 3] and all(leg["success"] for leg in legs)
    log = (tmp_path / "m" / "logs" / "supervisor.log").read_text()
    assert "WARN  mission: died" in log and "mission: ended: mission finished (exit 0)" in log


@pytest.mark.ros
@pytest.mark.slow
def test_a_killed_controller_is_respawned_and_the_mission_sends_its_leg_again(start_process,
                                                                             tmp_path):
    """The depth_controller dies mid-leg (SIGKILL): its action server and the goal's result
    die with it; the respawned controller holds the goal's setpoint and the mission sends the
    leg's goal again, so the run still ends with every leg done. Killed as leg 2 starts, the
    controller has taken the goal (the mission sees no result) or not yet (the request is
    lost: no answer): either way the mission sends it again. A goal sent again to the
    respawned controller may be lost the same way (DDS has not matched its new server yet):
    3 s for an answer, not the default 10 s (an answer from a matched server takes
    milliseconds)."""
    out, legs = _kill_in_leg_2(start_process, tmp_path, "c", "depth_controller",
                               "-p", "mission.goal_response_timeout_s:=3.0")
    assert "depth_controller died (killed by SIGKILL)" in out
    assert "respawned depth_controller" in out
    assert ("leg 2: the goal died with the controller" in out
            or "leg 2: no answer to the goal within" in out), out[-3000:]
    assert [leg["leg"] for leg in legs] == [1, 2, 3] and all(leg["success"] for leg in legs)
    assert legs[1]["resent"] >= 1 and legs[0]["resent"] == 0 and legs[2]["resent"] == 0


@pytest.mark.ros
def test_the_plant_dying_ends_the_run_and_stops_every_node(start_process, tmp_path):
    launcher = start_process([sys.executable, "-m", "vbs_bringup.launcher", "--real-time",
                              "--nodes", "plant,driver", "--runs-dir", str(tmp_path),
                              "--run-name", "p", "--no-summary"], name="launch-p")
    assert launcher.wait_for_output("driver configured and activated", 60), launcher.output()
    marker = str(tmp_path / "p" / "params.yaml")
    for pid in pids_with(marker, "plant"):
        os.kill(pid, signal.SIGKILL)
    assert launcher.proc.wait(timeout=60) == 1, launcher.output()
    out = launcher.output()
    assert "plant died (killed by SIGKILL)" in out and "the run ends" in out
    assert "driver deactivated (holds safe)" in out
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and pids_with(marker, "driver"):
        time.sleep(0.1)
    assert pids_with(marker, "driver") == []
