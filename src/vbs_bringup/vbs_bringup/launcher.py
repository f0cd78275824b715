"""Python launcher for the VBS graph: what `ros2 launch` would do, with no ros2 CLI.

Before it starts anything (and before the run folder exists) it checks every parameter of
every node it is about to start against that node's table (vbs_bringup.graph_parameters;
`-1` for a float becomes `-1.0`), loads the vehicle profiles they name and the mission (its
`faults:` schedule goes to the plant as `faults_file`): bad input is one line and exit
status 2. Then it starts the nodes as separate processes with one merged parameter file,
prefixes and streams their logs (and keeps a log file per node), and supervises them
(vbs_bringup.supervision: the driver, depth_controller, recorder and mission respawn with
backoff, the plant's death ends the run; every death and restart in logs/supervisor.log and
on /diagnostics as `vbs: supervisor`; lifecycle nodes are configured and activated after
every (re)spawn). Every node whose table has a `state_file` parameter gets
`runs/<run>/state/<node>.json`, its own file to resume from after a respawn. It shuts
everything down cleanly on Ctrl-C or when the mission finishes, then summarises the recorded
run (bag + summary.json + plot under runs/<run name>/; vbs_bringup.summary, in a process of
its own).

    python -m vbs_bringup.launcher --mission default_dive --sim-time
    python -m vbs_bringup.launcher --nodes plant,driver --real-time      # a subset
"""
from __future__ import annotations

import argparse
import datetime as _dt
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from vbs_control.nodes import depth_controller_params
from vbs_drivers.nodes import driver_params, hil_plant_params
from vbs_sim.mappings import deep_merge
from vbs_sim.nodes import plant_params
from vbs_sim.parameters import Check, ParameterError, ParamSpec
from vbs_sim.profile import load_profile

from vbs_bringup.dds_transport import TRANSPORTS, transport_env
from vbs_bringup.graph_parameters import NodeTable, check_graph_parameters, node_values
from vbs_bringup.mission import load_mission
from vbs_bringup.nodes import foxglove_params, mission_params, recorder_params
from vbs_bringup.supervised import SupervisedGraph
from vbs_sim import topics

CONFIG_DIR = Path(__file__).parent / "config"
ALL_NODES = ("recorder", "plant", "driver", "depth_controller", "mission")
STATE_DIR = "state"          # in the run folder: <node>.json for nodes with a state_file
STATE_FILE_PARAM = "state_file"
AUTOSTART_PARAM = "autostart"   # a lifecycle node that would configure/activate itself
OPTIONAL_NODES = ("foxglove",)     # started only when asked (--foxglove or --nodes)


@dataclass
class NodeSpec:
    """One process of the graph: the ROS package, its executable and its role."""
    name: str
    package: str
    executable: str
    parameters: tuple[ParamSpec, ...] = ()   # its table (checked before anything starts)
    checks: tuple[Check, ...] = ()
    extra_args: list[str] = field(default_factory=list)
    lifecycle: bool = False    # the launcher configures and activates it after each spawn

    def table(self) -> NodeTable:
        return NodeTable(self.name, self.parameters, self.checks)

    def command(self, namespace: str, params_file: Path, extra_params=()) -> list[str]:
        """The command line; ``extra_params`` ("name:=value") follow the params file."""
        script = Path(sys.prefix) / "lib" / self.package / self.executable
        exe = [str(script)] if script.exists() else [sys.executable, "-m", self._module()]
        return [*exe, *self.extra_args, "--ros-args", "-r", f"__ns:={namespace}",
                "-r", f"__node:={self.name}", "--params-file", str(params_file),
                *[a for p in extra_params for a in ("-p", p)]]

    def _module(self) -> str:
        return {"plant": "vbs_sim.nodes.plant_node", "driver": "vbs_drivers.nodes.driver_node",
                "depth_controller": "vbs_control.nodes.depth_controller_node",
                "recorder": "vbs_bringup.nodes.recorder_node",
                "hil_plant": "vbs_drivers.nodes.hil_plant_node",
                "mission": "vbs_bringup.nodes.mission_node",
                "foxglove": "vbs_bringup.nodes.foxglove_node"}[self.executable]


# hardware in the loop: the plant drives the compiled firmware in simavr, whose pty the
# driver's serial backend opens (node name stays "plant" so parameters and topics match)
HIL_PLANT = NodeSpec("plant", "vbs_drivers", "hil_plant", hil_plant_params.PARAMETERS,
                     hil_plant_params.CHECKS)
HIL_PTY_LINK = "uno.pty"    # in the run folder: symlink to the emulator's pty

NODE_SPECS = {
    "recorder": NodeSpec("recorder", "vbs_bringup", "recorder", recorder_params.PARAMETERS,
                         recorder_params.CHECKS),
    "plant": NodeSpec("plant", "vbs_sim", "plant", plant_params.PARAMETERS, plant_params.CHECKS),
    "driver": NodeSpec("driver", "vbs_drivers", "driver", driver_params.PARAMETERS,
                       driver_params.CHECKS, lifecycle=True),
    "depth_controller": NodeSpec("depth_controller", "vbs_control", "depth_controller",
                                 depth_controller_params.PARAMETERS,
                                 depth_controller_params.CHECKS),
    "mission": NodeSpec("mission", "vbs_bringup", "mission", mission_params.PARAMETERS,
                        mission_params.CHECKS),
    # the live view (supervision.DEFAULT_POLICY: respawned, never stops the vehicle)
    "foxglove": NodeSpec("foxglove", "vbs_bringup", "foxglove", foxglove_params.PARAMETERS,
                         foxglove_params.CHECKS),
}


def parse_value(text: str):
    """A `-p name:=value` value, typed as YAML would type it."""
    return yaml.safe_load(text)


def build_parameters(args, run_dir: Path) -> dict:
    params = yaml.safe_load((CONFIG_DIR / "graph.yaml").read_text())
    for extra in args.params_file or []:
        params = deep_merge(params, yaml.safe_load(Path(extra).read_text()) or {})
    sim = args.time_mode == "sim"
    mode = {
        "/**": {"ros__parameters": {"use_sim_time": sim}},
        # lockstep waits for the recorder too, when there is one: the bag starts at t = 0
        "/**/plant": {"ros__parameters": {"publish_clock": sim, "lockstep": sim,
                                          "lockstep_wait_recorder": sim and "recorder" in [
                                              n.strip() for n in args.nodes.split(",")]}},
        "/**/recorder": {"ros__parameters": {"output": str(run_dir / "bag")}},
        "/**/mission": {"ros__parameters": {"mission": str(args.mission),
                                            "result_file": str(run_dir / "mission.json")}},
    }
    if args.profile:
        mode["/**"]["ros__parameters"]["profile"] = args.profile
    if args.backend == "hil":
        pty = str(run_dir / HIL_PTY_LINK)
        mode["/**/plant"]["ros__parameters"].update({"pty_link": pty})
        mode["/**/driver"] = {"ros__parameters": {"backend": "serial", "port": pty}}
        mode["/**/depth_controller"] = {"ros__parameters": {      # the co-simulation's lags
            "hold.step_latency_s": hil_plant_params.STEP_LATENCY_S,
            "count_latency_s": hil_plant_params.COUNT_LATENCY_S}}
    elif args.backend:
        mode["/**/driver"] = {"ros__parameters": {"backend": args.backend}}
    for name, spec in NODE_SPECS.items():
        node_mode = mode.setdefault(f"/**/{name}", {"ros__parameters": {}})["ros__parameters"]
        declared = {p.name for p in spec.parameters}
        if STATE_FILE_PARAM in declared:     # each node's own file to resume from
            node_mode[STATE_FILE_PARAM] = str(run_dir / STATE_DIR / f"{name}.json")
        if spec.lifecycle and AUTOSTART_PARAM in declared:   # the launcher drives it
            node_mode[AUTOSTART_PARAM] = False
    if args.backend in (None, "sim", "hil"):
        # a simulated unit has no calibration of its own: keep a real unit's file
        # (~/.config/vbs/calibration.yaml) out of simulated runs
        mode.setdefault("/**/driver", {"ros__parameters": {}})["ros__parameters"][
            "calibration_file"] = str(run_dir / "calibration.yaml")
    params = deep_merge(params, mode)
    for item in args.param or []:   # node.name:=value or name:=value (all nodes)
        key, _, value = item.partition(":=")
        node, _, name = key.partition(".")
        if node not in NODE_SPECS:     # a graph-wide name (which may contain dots itself)
            node, name = "", key
        scope = f"/**/{node}" if node else "/**"
        params = deep_merge(params, {scope: {"ros__parameters": {name: parse_value(value)}}})
    return params


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m vbs_bringup.launcher", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mission", default="default_dive",
                   help="mission YAML path or bundled name (default: default_dive)")
    t = p.add_mutually_exclusive_group()
    t.add_argument("--sim-time", dest="time_mode", action="store_const", const="sim",
                   help="simulated time in lockstep, as fast as the graph keeps up (default)")
    t.add_argument("--real-time", dest="time_mode", action="store_const", const="real",
                   help="wall-clock time")
    p.set_defaults(time_mode="sim")
    p.add_argument("--nodes", default=",".join(ALL_NODES),
                   help=f"comma-separated subset of {','.join(ALL_NODES + OPTIONAL_NODES)}")
    p.add_argument("--namespace", default=topics.DEFAULT_NAMESPACE)
    p.add_argument("--profile", help="vbs_sim vehicle profile for every node")
    p.add_argument("--backend", choices=["sim", "serial", "hil"],
                   help="driver backend: sim (topics to the plant), serial (a real Uno on "
                        "driver.port), hil (the compiled firmware in simavr between the "
                        "driver and the plant; implies --real-time)")
    p.add_argument("--params-file", action="append", help="extra ROS params file(s) to merge")
    p.add_argument("-p", "--param", action="append",
                   help="override: [node.]name:=value, e.g. plant.initial_depth_m:=5.0")
    p.add_argument("--runs-dir", default="runs", help="where run folders go (default: runs)")
    p.add_argument("--run-name", help="run folder name (default: <mission>-<timestamp>)")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for the graph")
    p.add_argument("--no-summary", action="store_true", help="skip the post-run summary")
    p.add_argument("--dds-transport", choices=TRANSPORTS, default="udp",
                   help="Fast DDS transports of the graph's processes: udp (default: no "
                        "shared memory, so a killed process leaves nothing in /dev/shm; "
                        "vbs_bringup.dds_transport) or shm (Fast DDS's default); a profiles "
                        "file set in the environment wins")
    p.add_argument("--foxglove", action="store_true",
                   help="also start the foxglove node: a Foxglove WebSocket server on "
                        "foxglove.host:foxglove.port (default 127.0.0.1:8765) for the live view")
    args = p.parse_args(argv)
    args.explicit_sim_time = "--sim-time" in (argv if argv is not None else sys.argv)
    return args


def node_specs(args, names: list[str]) -> list[NodeSpec]:
    """The processes to start, in start order (the HIL plant for ``--backend hil``)."""
    return [HIL_PLANT if (n == "plant" and args.backend == "hil") else NODE_SPECS[n]
            for n in ALL_NODES + OPTIONAL_NODES if n in names]


def checked_parameters(args, specs: list[NodeSpec], run_dir: Path) -> dict:
    """The merged parameters, every value checked and converted for the nodes about to
    start, and the profiles and the mission they name loaded; ParameterError (a
    ValueError, one line) otherwise. Creates nothing."""
    try:
        params = build_parameters(args, run_dir)
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f"params file: {' '.join(str(exc).split())}") from None
    graph = node_specs(args, list(ALL_NODES + OPTIONAL_NODES))
    params = check_graph_parameters(params, [s.table() for s in specs], args.namespace,
                                    [s.table() for s in graph])
    profiles = set()
    for spec in specs:
        values = node_values(params, spec.name, args.namespace)
        table = {p.name: p for p in spec.parameters}
        if "profile" in table:
            profiles.add(values.get("profile", table["profile"].default))
    for profile in sorted(profiles):
        load_profile(profile)
    started = {s.name for s in specs}
    if started & {"mission", "plant"}:
        mission = load_mission(node_values(params, "mission", args.namespace).get(
            "mission", next(p.default for p in mission_params.PARAMETERS
                            if p.name == "mission")))
        plant = node_values(params, "plant", args.namespace)
        if "plant" in started and mission.faults and not plant.get("faults_file"):
            params = deep_merge(params, {"/**/plant": {"ros__parameters": {
                "faults_file": str(mission.path)}}})
    return params


def main(argv=None) -> int:
    args = parse_args(argv)
    names = [n.strip() for n in args.nodes.split(",") if n.strip()]
    if args.foxglove and "foxglove" not in names:
        names.append("foxglove")
    unknown = sorted(set(names) - set(NODE_SPECS))
    if unknown:
        print(f"[launch] unknown node(s) {unknown}; choose from {', '.join(ALL_NODES + OPTIONAL_NODES)}")
        return 2
    if args.backend == "hil":
        if args.time_mode == "sim" and args.explicit_sim_time:
            print("[launch] --backend hil runs in real time (the emulated Uno keeps wall "
                  "time); ignoring --sim-time")
        args.time_mode = "real"
    mission_name = Path(str(args.mission)).stem
    run_name = args.run_name or f"{mission_name}-{_dt.datetime.now():%Y%m%d-%H%M%S}"
    run_dir = Path(args.runs_dir) / run_name
    specs = node_specs(args, names)
    try:
        params = checked_parameters(args, specs, run_dir)
    except ValueError as exc:   # ParameterError, ProfileError, MissionError: one line
        print(f"[launch] configuration error: {exc}", file=sys.stderr, flush=True)
        return 2
    run_dir.mkdir(parents=True, exist_ok=True)
    params_file = run_dir / "params.yaml"
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    shutil.rmtree(run_dir / STATE_DIR, ignore_errors=True)   # a new run resumes nothing
    (run_dir / STATE_DIR).mkdir()

    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    if args.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(args.domain_id)
    transport = transport_env(args.dds_transport, env)
    env.update(transport)
    os.environ.update(transport)      # the launcher's own supervisor node, likewise
    launcher = SupervisedGraph(
        specs, args.namespace, params_file, run_dir / "logs", env,
        hardware_id=f"launcher {run_name}", use_sim_time=args.time_mode == "sim",
        domain_id=int(env["ROS_DOMAIN_ID"]) if env.get("ROS_DOMAIN_ID") else None,
        bag_dir=run_dir / "bag")
    print(f"[launch] run '{run_name}' in {run_dir} ({args.time_mode} time, nodes: "
          f"{', '.join(s.name for s in specs)}, ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')})",
          flush=True)
    wall_start = time.monotonic()
    launcher.install_signal_handlers()
    launcher.start()
    code = launcher.watch()
    launcher.shutdown()
    wall_s = time.monotonic() - wall_start
    print(f"[launch] graph stopped after {wall_s:.1f} s wall: {launcher.stop_reason}", flush=True)
    if "recorder" in names and not args.no_summary and (run_dir / "bag").exists():
        summary = subprocess.run([sys.executable, "-m", "vbs_bringup.summary", str(run_dir),
                                  "--wall-time-s", repr(wall_s)])
        if code == 0 and summary.returncode != 0:
            code = 1
    return code


if __name__ == "__main__":
    sys.exit(main())
