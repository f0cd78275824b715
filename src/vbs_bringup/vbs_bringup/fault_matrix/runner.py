"""One case of the fault matrix, the way safety.md says to test: the plant alone in one
launcher (free-running simulated time at a real-time factor, so it never waits for the dead:
the water), the vehicle computer (recorder, driver, depth_controller, mission running the
default dive) in a second launcher, the fault monitor (nodes/fault_monitor.py) in this
process. At the case's trigger on the true depth a process is killed with SIGKILL (or the
plant's own fault schedule fires: the mission file's ``faults:``); the true depth is watched
for ``observe_s`` of sim time (less once the vehicle rests at the surface). Then the bag of
the vehicle computer is checked: readable by every reader up to the fault (a bag the killed
vehicle computer left is repaired first, as its launcher would have).
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from vbs_sim.faults import TriggerWatch

from vbs_bringup.bag.reader import BagError, open_bag
from vbs_bringup.bag.repair import bag_is_complete
from vbs_bringup.bag.writer import repair_bag
from vbs_bringup.fault_matrix.cases import HIL, VEHICLE, Case, mission_text
from vbs_bringup.fault_matrix.judge import SURFACE_M, Verdict, judge
from vbs_bringup.nodes.fault_monitor import FaultMonitor
from vbs_bringup.processes import pids_with

NAMESPACE = "/vbs"
VEHICLE_NODES = "recorder,driver,depth_controller,mission"
START_TIMEOUT_S = 90.0        # [s, wall] for the plant's first state
TRIGGER_TIMEOUT_S = 1500.0    # [s, sim] for the trigger after the plant's first state
                              # (the dive ends at ~400 s)
RESTING_S = 20.0              # [s, sim] at the surface after the fault: the case may end
STOP_TIMEOUT_S = 30.0         # [s, wall] for a launcher to stop on SIGINT
SHM_ERROR = "RTPS_TRANSPORT_SHM"
AUTONOMY = {0: "HOST", 1: "LINK_LOSS_DRAIN", 2: "GUARD_DRAIN", 3: "SAFE_HOLD"}


@dataclass
class CaseResult:
    case: Case
    verdict: Verdict
    t_fault_s: float            # [s, sim] nan when the trigger was never reached
    bag: str                    # what the bag check found
    notes: str                  # what the software did (failsafes, autonomy, respawns)
    shm_errors: int             # Fast DDS shared-memory error lines in the case's logs
    wall_s: float
    rtf: float                  # achieved sim/wall over the case
    run_dir: Path
    extra: dict = field(default_factory=dict)


def _launcher(python: str, case_dir: Path, name: str, domain_id: int, *args: str) -> list[str]:
    return [python, "-m", "vbs_bringup.launcher", "--runs-dir", str(case_dir), "--run-name",
            name, "--no-summary", "--domain-id", str(domain_id), *args]


def kill_target(vehicle: subprocess.Popen, vehicle_dir: Path, target: str) -> str:
    """SIGKILL one node of the vehicle computer, or all of it at once (a power loss: the
    launcher frozen first so it respawns nothing, every node killed, then the launcher)."""
    marker = str(vehicle_dir / "params.yaml")
    if target == VEHICLE:
        os.kill(vehicle.pid, signal.SIGSTOP)
        nodes = pids_with(marker)
        for pid in nodes:
            os.kill(pid, signal.SIGKILL)
        os.kill(vehicle.pid, signal.SIGKILL)
        return f"killed the vehicle launcher (pid {vehicle.pid}) and its {len(nodes)} nodes"
    pids = pids_with(marker, target)
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    return f"killed {target} (pid {', '.join(map(str, pids)) or 'none found'})"


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def check_bag(bag_dir: Path, t_fault: float) -> tuple[bool, str]:
    """Readable by open_bag (rosbags) and mcap-ros2-support (file by file), and how close
    to the fault its plant/state record reaches."""
    if not bag_dir.exists():
        return False, "no bag"
    repaired = ""
    if not bag_is_complete(bag_dir):
        scan = repair_bag(bag_dir)
        repaired = f"repaired {len(scan.repairs)} file(s), "
    try:
        with open_bag(bag_dir) as bag:
            times = np.array([m.log_time_ns for m in bag.messages(["/vbs/plant/state"])]) / 1e9
            files = [p.name for p in bag.files]
    except BagError as exc:
        return False, f"unreadable: {exc.reason}"
    problem = decode_with_mcap_ros2(bag_dir, files)
    if problem:
        return False, problem
    before = times[times <= t_fault] if math.isfinite(t_fault) else times
    if not len(before):
        return False, "no plant/state before the fault"
    gap = t_fault - before[-1] if math.isfinite(t_fault) else 0.0
    return True, f"{repaired}{len(files)} file(s), to {gap:.1f} s before"


def decode_with_mcap_ros2(bag_dir: Path, files: list[str]) -> str:
    """'' when mcap-ros2-support decodes every message of every file, else what failed."""
    for name in files:
        try:
            with open(bag_dir / name, "rb") as f:
                for _ in make_reader(f, decoder_factories=[DecoderFactory()]
                                     ).iter_decoded_messages():
                    pass
        except Exception as exc:   # any reader error is the finding
            return f"mcap-ros2-support: {name}: {type(exc).__name__}: {exc}"
    return ""


def _t_back(supervisors: dict, target: str, t_fault: float) -> float | None:
    """When the vehicle launcher's supervisor reported the killed node running again."""
    for t, values in supervisors.get("launcher vehicle", []):
        if t >= t_fault and values.get(target) == "running" \
                and int(values.get(f"{target}.restarts", "0")) >= 1:
            return t
    return None


def _notes(snap: dict, t_fault: float, target: str) -> str:
    out = []
    fails = [(t, r) for t, r in snap["failsafes"] if r and t >= t_fault - 1.0]
    if fails:
        out.append("driver failsafe " + ", ".join(f"{r} +{t - t_fault:.0f} s"
                                                  for t, r in fails[:3]))
    auto = [(t, a) for t, a in snap["autonomy"] if a and t >= t_fault - 1.0]
    if auto:
        out.append("Uno " + ", ".join(f"{AUTONOMY.get(a, a)} +{t - t_fault:.0f} s"
                                      for t, a in auto[:3]))
    if snap.get("drop_weight") is not None:
        t, z = snap["drop_weight"]
        out.append(f"drop weight released ({snap.get('drop_reason') or 'reason not seen'}) "
                   f"+{t - t_fault:.0f} s at {z:.1f} m")
    sup = snap["supervisors"].get("launcher vehicle", [])
    if sup:
        restarts = {k[:-9]: v for k, v in sup[-1][1].items()
                    if k.endswith(".restarts") and v != "0"}
        if restarts:
            out.append("respawns " + ", ".join(f"{k} {v}" for k, v in restarts.items()))
        managed = sup[-1][1].get("driver.lifecycle")
        if managed:
            out.append(f"driver lifecycle {managed}")
    return "; ".join(out)


def _shm_errors(case_dir: Path) -> int:
    count = 0
    for log in case_dir.rglob("*.log"):
        count += log.read_text(errors="replace").count(SHM_ERROR)
    return count


def run_case(case: Case, out_dir: Path, domain_id: int, rtf: float = 5.0,
             python: str = sys.executable, say=print) -> CaseResult:
    """Run one case (see the module doc) in ``out_dir/<case name>/``."""
    case_dir = out_dir / case.name
    shutil.rmtree(case_dir, ignore_errors=True)
    case_dir.mkdir(parents=True)
    mission = case_dir / "mission.yaml"
    mission.write_text(mission_text(case))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if case.backend == HIL:
        water_mode = ["--backend", "hil"]
        vehicle_mode = ["--real-time", "--backend", "serial",
                        "-p", f"driver.port:={case_dir / 'water' / 'uno.pty'}",
                        "-p", f"driver.calibration_file:={case_dir / 'vehicle' / 'cal.yaml'}"]
    else:
        water_mode = ["--sim-time", "-p", "plant.lockstep:=false",
                      "-p", f"plant.real_time_factor:={rtf}"]
        vehicle_mode = ["--sim-time"]
    extra = [a for p in case.params for a in ("-p", p)]
    wall0 = time.monotonic()
    monitor = FaultMonitor(NAMESPACE, domain_id)
    logs = {n: open(case_dir / f"{n}-launcher.log", "wb") for n in ("water", "vehicle")}
    water = subprocess.Popen(_launcher(python, case_dir, "water", domain_id, "--nodes", "plant",
                                       "--mission", str(mission), *water_mode, *extra),
                             stdout=logs["water"], stderr=subprocess.STDOUT, env=env)
    vehicle = None
    t_fault, t_end, action = math.nan, math.nan, ""
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while monitor.latest() is None and time.monotonic() < deadline and water.poll() is None:
            time.sleep(0.1)
        if monitor.latest() is None:
            raise RuntimeError("the plant launcher published no plant/state")
        vehicle = subprocess.Popen(_launcher(python, case_dir, "vehicle", domain_id, "--nodes",
                                             VEHICLE_NODES, "--mission", str(mission),
                                             *vehicle_mode, *extra),
                                   stdout=logs["vehicle"], stderr=subprocess.STDOUT, env=env)
        watch, seen, resting_since = TriggerWatch(case.trigger), 0, None
        t_first = monitor.latest()[0]      # sim time, or wall-clock time in real time (HIL)
        while water.poll() is None:
            states = monitor.snapshot()["states"][seen:]
            seen += len(states)
            for t, depth in states:
                if math.isnan(t_fault) and watch.due(t, depth):
                    t_fault = t
                    action = (kill_target(vehicle, case_dir / "vehicle", case.target)
                              if case.kills else f"plant fault {case.target} (schedule)")
                    say(f"  t = {t - t_first:.1f} s, true depth {depth:.1f} m: {action}")
                if not math.isnan(t_fault):
                    resting_since = (None if depth > SURFACE_M else
                                     resting_since if resting_since is not None else t)
                t_end = t
            if math.isnan(t_fault) and t_end - t_first > TRIGGER_TIMEOUT_S:
                break
            if not math.isnan(t_fault) and (t_end >= t_fault + case.observe_s or (
                    resting_since is not None and t_end - resting_since >= RESTING_S)):
                break
            time.sleep(0.05)
    finally:
        # the water first: the vehicle's recorder, stopped last by its launcher, then drains
        # a graph gone quiet (drain_quiet_s) instead of a plant that still publishes (its
        # drain_timeout_s, 5 s)
        for proc in (water, vehicle):
            if proc is not None:
                _stop(proc)
        for f in logs.values():
            f.close()
        snap = monitor.snapshot()
        monitor.close()
    wall_s = time.monotonic() - wall0
    bag_ok, bag_text = check_bag(case_dir / "vehicle" / "bag", t_fault)
    states = np.array(snap["states"] or [(0.0, 0.0)])
    status = np.array(snap["status"] or [(0.0, 0.0, 0)], dtype=float)
    order = np.argsort(states[:, 0], kind="stable")
    t_back = (_t_back(snap["supervisors"], case.target, t_fault)
              if case.kills and case.target != VEHICLE and not math.isnan(t_fault) else None)
    verdict = judge(states[order, 0], states[order, 1], status[:, 0], status[:, 1],
                    t_fault if not math.isnan(t_fault) else math.inf, t_back, bag_ok, bag_text,
                    mode=status[:, 2].astype(int))
    sim_s = float(states[:, 0].max() - states[:, 0].min()) if len(states) > 1 else 0.0
    result = CaseResult(case, verdict, t_fault, bag_text, _notes(snap, t_fault, case.target),
                        _shm_errors(case_dir), wall_s, sim_s / wall_s if wall_s else 0.0,
                        case_dir, {"action": action, "t_back_s": t_back,
                                   "drop_weight": snap.get("drop_weight"),
                                   "drop_reason": snap.get("drop_reason", "")})
    (case_dir / "result.yaml").write_text(yaml.safe_dump(result_dict(result), sort_keys=False))
    return result


def result_dict(r: CaseResult) -> dict:
    v = r.verdict

    def num(x):
        return None if x is None or (isinstance(x, float) and math.isnan(x)) else round(x, 2)
    return {"case": r.case.name, "group": r.case.group, "target": r.case.target,
            "phase": r.case.phase, "trigger": r.case.trigger.describe(),
            "t_fault_s": num(r.t_fault_s), "depth_at_fault_m": num(v.depth_at_fault_m),
            "max_depth_m": num(v.max_depth_m), "outcome": v.outcome,
            "outcome_after_s": num(v.outcome_after_s), "passed": v.passed, "why": v.why,
            "bag": r.bag, "notes": r.notes, "shm_errors": r.shm_errors,
            "wall_s": num(r.wall_s), "rtf": num(r.rtf), "action": r.extra.get("action", ""),
            "t_back_s": num(r.extra.get("t_back_s")),
            "drop_weight_released_s": (num(r.extra["drop_weight"][0] - r.t_fault_s)
                                       if r.extra.get("drop_weight") else None),
            "drop_weight_release_depth_m": (num(r.extra["drop_weight"][1])
                                            if r.extra.get("drop_weight") else None),
            "drop_weight_reason": r.extra.get("drop_reason", "")}
