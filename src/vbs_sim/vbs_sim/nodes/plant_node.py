"""Plant node: the simulated VBS and, for the driver's sim backend, the Uno in front of it.

Steps vbs_sim.plant.Plant (heave eq. 13-18, tank eq. 3-4, pump, valves) at a fixed rate,
takes pump and valve commands, and publishes what the Uno would report (raw ADC counts,
flow pulses, actuator states) plus the ground truth for analysis. With ``publish_clock`` it
drives simulated time on /clock; with ``lockstep`` it waits after each telemetry frame for
the driver's answer to it (docs/contracts.md), so the graph runs as fast as it keeps up.
Hardware faults (vbs_sim.faults) come from the ``faults_file`` schedule and the
``inject_fault`` service (nodes/fault_injection.py); a link loss cuts the Uno's serial link
here: no command reaches it, no telemetry leaves it (and lockstep stops waiting).
"""
from __future__ import annotations

import math
import sys
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure
from std_msgs.msg import Header

from vbs_interfaces.msg import PumpCommand, TankState, UnoTelemetry, ValveCommand, VehicleState
from vbs_sim import topics
from vbs_sim.faults import PlantFaults, load_schedule
from vbs_sim.nodes import plant_params
from vbs_sim.nodes.common import (
    declare_parameters,
    diagnostic_status,
    run_node,
    s_to_stamp,
    stamp_to_s,
)
from vbs_sim.nodes.fault_injection import FaultInjection
from vbs_sim.plant import Plant
from vbs_sim.profile import load_profile
from vbs_sim.simulated_uno import SimulatedUno, UnoConfig
from vbs_sim.uno_guard import guard_config
from vbs_sim.uno_stage import UnoStage, advance_plant

FRAME_ID = "vbs"


class PlantNode(Node):
    NODE_NAME = "plant"
    PARAMETERS = plant_params.PARAMETERS   # a subclass (the HIL plant) extends the table
    CHECKS = plant_params.CHECKS
    # real time: the plant meets its Uno stage this many times a frame and publishes once a
    # frame (the HIL plant's make_uno sets its co-simulation ticks)
    ticks_per_frame = 1

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.cfg = v = declare_parameters(self, self.PARAMETERS, self.CHECKS)
        self.frame_dt_s = 1.0 / v["telemetry_rate_hz"]
        self.substeps = max(1, round(self.frame_dt_s / v["physics_dt_s"]))
        profile = load_profile(v["profile"])
        self.faults = PlantFaults(load_schedule(v["faults_file"]) if v["faults_file"] else ())
        self.plant = Plant(profile, initial_depth_m=v["initial_depth_m"],
                           initial_water_mass_kg=(None if v["initial_water_mass_kg"] < 0
                                                  else v["initial_water_mass_kg"]),
                           seed=None if v["seed"] < 0 else v["seed"], faults=self.faults)
        self.uno = self.make_uno(profile)
        self.tick = 0
        # the Uno stage (the twin) is not thread-safe: commands arrive on the executor's
        # thread while the simulated-time thread steps it
        self.uno_lock = threading.RLock()

        # only what this plant really publishes, so other nodes see the true graph
        if v["publish_clock"]:
            self.clock_pub = self.create_publisher(Clock, topics.CLOCK, 10)
        if self.uno.publishes_telemetry:
            self.telemetry_pub = self.create_publisher(UnoTelemetry, topics.UNO_TELEMETRY, 10)
        self.pressure_pub = self.create_publisher(FluidPressure, topics.PLANT_PRESSURE, 10)
        self.state_pub = self.create_publisher(VehicleState, topics.PLANT_STATE, 10)
        self.tank_pub = self.create_publisher(TankState, topics.PLANT_TANK, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(PumpCommand, topics.PUMP_COMMAND, self.on_pump, 10)
        self.create_subscription(ValveCommand, topics.VALVE_COMMAND, self.on_valves, 10)
        self.fault_injection = FaultInjection(self, self.faults)

        self.answered = threading.Condition()
        self.pump_stamp_s = -math.inf
        self.valve_stamp_s = -math.inf
        self.lockstep_timeouts = 0
        self.last_diag_s = -math.inf
        self.t_s = 0.0
        self.steps = 0
        self.running = True
        self.wall_start = time.monotonic()
        if v["publish_clock"]:
            self.thread = threading.Thread(target=self.run_sim_time, daemon=True)
            self.thread.start()
        else:
            self.last_wall = time.monotonic()
            self.create_timer(self.frame_dt_s / self.ticks_per_frame, self.on_real_time_tick)
        self.get_logger().info(
            f"plant ready: profile {profile.name}, {v['telemetry_rate_hz']:.0f} Hz frames, "
            f"{self.substeps} RK4 steps each, "
            f"{'simulated time' + (' (lockstep)' if v['lockstep'] else '') if v['publish_clock'] else 'real time'}")

    def make_uno(self, profile) -> UnoStage:
        """What stands between the plant and the driver. Here the simulated Uno of the sim
        backend; vbs_drivers' hil_plant node puts the real firmware (simavr) there."""
        return SimulatedUno(UnoConfig(
            oversample=self.cfg["uno_oversample"], pump_supply_v=self.cfg["uno_pump_supply_v"],
            watchdog_s=self.cfg["uno_watchdog_s"],
            guard=guard_config(profile)), self.plant)   # boots: first reading before frame 1

    # --- commands from the driver ---------------------------------------------------
    def on_pump(self, msg: PumpCommand):
        if not self.faults.link_lost:   # fault: the serial link is cut
            with self.uno_lock:
                self.uno.command_pump(msg.direction, msg.voltage_v, self.t_s, msg.pulse_ms)
        with self.answered:
            self.pump_stamp_s = max(self.pump_stamp_s, stamp_to_s(msg.header.stamp))
            self.answered.notify_all()

    def on_valves(self, msg: ValveCommand):
        if not self.faults.link_lost:
            with self.uno_lock:
                self.uno.command_valves(msg.fill_valve_open, msg.drain_valve_open, self.t_s,
                                        msg.pulse_ms)
                if msg.release_drop_weight:
                    self.uno.command_drop_weight(self.t_s)
        with self.answered:
            self.valve_stamp_s = max(self.valve_stamp_s, stamp_to_s(msg.header.stamp))
            self.answered.notify_all()

    # --- time ---------------------------------------------------------------------------
    def run_sim_time(self):
        """The simulated-time loop (its own thread). A Ctrl-C shuts the context down while
        the loop may be publishing: what that raises ends the loop quietly; while the node
        runs, an error is an error."""
        try:
            self._sim_time_loop()
        except Exception:
            if self.running and rclpy.ok():
                raise

    def _sim_time_loop(self):
        lockstep = self.cfg["lockstep"]
        if lockstep:
            self.wait_for_driver()
        rtf = self.cfg["real_time_factor"]
        while self.running and rclpy.ok():
            self.publish_frame()
            if lockstep and not self.faults.link_lost:
                self.wait_for_answer(self.t_s)
            elif rtf > 0.0:
                ahead = self.t_s / rtf - (time.monotonic() - self.wall_start)
                if ahead > 0:
                    time.sleep(ahead)
            self.advance(self.frame_dt_s)
            self.steps += 1
            self.t_s = self.steps * self.frame_dt_s   # no rounding drift in simulated time

    def wait_for_driver(self):
        deadline = time.monotonic() + self.cfg["startup_timeout_s"]
        while self.running and rclpy.ok() and time.monotonic() < deadline:
            self.clock_pub.publish(Clock(clock=s_to_stamp(self.t_s)))
            if (self.count_subscribers(topics.UNO_TELEMETRY) > 0
                    and self.count_publishers(topics.PUMP_COMMAND) > 0
                    and self.count_publishers(topics.VALVE_COMMAND) > 0
                    and not self.unrecorded_topics()):
                time.sleep(0.5)   # let the matched endpoints finish discovery both ways
                return
            time.sleep(0.05)
        missing = self.unrecorded_topics()
        if missing:
            self.get_logger().warning(f"lockstep: the recorder has not subscribed to "
                                      f"{', '.join(missing)}; their start is not recorded")
        else:
            self.get_logger().warning("lockstep: no driver matched; stepping on timeouts")

    def unrecorded_topics(self) -> list[str]:
        """With lockstep_wait_recorder: the topics of the first frames (/clock, the plant's,
        the driver's) the recorder does not subscribe to yet (its discovery of a new
        participant can take seconds of wall time: tens of simulated seconds)."""
        if not self.cfg["lockstep_wait_recorder"]:
            return []
        wanted = (topics.CLOCK, topics.UNO_TELEMETRY, topics.PLANT_STATE, topics.PLANT_TANK,
                  topics.PLANT_PRESSURE, topics.DEPTH, topics.PUMP_COMMAND,
                  topics.VALVE_COMMAND)
        missing = []
        for topic in wanted:
            name = self.resolve_topic_name(topic)
            if not any(i.node_name == topics.RECORDER_NODE
                       for i in self.get_subscriptions_info_by_topic(name)):
                missing.append(name)
        return missing

    def wait_for_answer(self, t_s: float):
        deadline = time.monotonic() + self.cfg["lockstep_timeout_s"]
        with self.answered:
            while min(self.pump_stamp_s, self.valve_stamp_s) < t_s - 1e-9:
                left = deadline - time.monotonic()
                if left <= 0 or not self.running:
                    self.lockstep_timeouts += 1
                    return
                self.answered.wait(left)

    def on_real_time_tick(self):
        now = time.monotonic()
        elapsed, self.last_wall = now - self.last_wall, now
        self.advance(min(elapsed, 10 * self.frame_dt_s))
        self.tick = (self.tick + 1) % self.ticks_per_frame
        if self.tick == 0:
            self.publish_frame()

    def advance(self, dt_s: float):
        """dt_s of physics in equal steps, each split where the Uno changes an output by
        itself (a pulse edge: a 12 ms valve pulse lets 12 ms of flow through)."""
        with self.uno_lock:
            advance_plant(self.plant, self.uno, self.t_s, dt_s, self.cfg["physics_dt_s"])
            self.t_s += dt_s
            self.uno.sample(self.plant, dt_s)

    # --- outputs ----------------------------------------------------------------------
    def stamp_now(self) -> Time:
        if self.cfg["publish_clock"]:
            return s_to_stamp(self.t_s)
        return self.get_clock().now().to_msg()

    def publish_frame(self):
        stamp = self.stamp_now()
        if self.cfg["publish_clock"]:
            self.clock_pub.publish(Clock(clock=stamp))
        header = Header(stamp=stamp, frame_id=FRAME_ID)
        s = self.plant.state
        self.fault_injection.log_events()
        if self.uno.publishes_telemetry and not self.faults.link_lost:
            with self.uno_lock:
                fields = self.uno.telemetry_fields(self.plant)
            self.telemetry_pub.publish(UnoTelemetry(header=header, **fields))
        self.pressure_pub.publish(FluidPressure(header=header, fluid_pressure=s.sea_pressure_pa,
                                                variance=0.0))
        self.state_pub.publish(VehicleState(
            header=header, depth_m=s.depth_m, heave_velocity_mps=s.heave_velocity_mps,
            heave_acceleration_mps2=s.heave_acceleration_mps2,
            net_buoyancy_kg=s.net_buoyancy_kg, total_mass_kg=s.total_mass_kg,
            water_density_kgpm3=s.water_density_kgpm3, sea_pressure_pa=s.sea_pressure_pa,
            pump_power_w=s.pump_power_w, pump_energy_j=s.pump_energy_j,
            valve_energy_j=s.valve_energy_j, on_surface=s.on_surface, on_floor=s.on_floor,
            drop_weight_released=s.drop_weight_released))
        self.tank_pub.publish(TankState(
            header=header, water_mass_kg=s.water_mass_kg, water_volume_m3=s.water_volume_m3,
            fill_fraction=s.fill_fraction, inner_volume_m3=self.plant.tank.inner_volume_m3,
            air_pressure_pa=s.tank_air_pressure_pa, relief_valve_open=s.relief_valve_open,
            at_empty_limit=s.water_mass_kg <= 1e-6,
            at_full_limit=s.water_volume_m3 >= self.plant.tank.max_water_volume_m3 - 1e-9))
        t_s = stamp_to_s(stamp)
        if t_s - self.last_diag_s >= self.cfg["diagnostics_period_s"]:
            self.last_diag_s = t_s
            self.publish_diagnostics(header)

    def publish_diagnostics(self, header: Header):
        wall = time.monotonic() - self.wall_start
        level, message = DiagnosticStatus.OK, "simulating"
        if self.uno.failsafe_active:
            level, message = DiagnosticStatus.WARN, f"Uno autonomy: {self.uno.autonomy_name}"
        if self.faults.active:
            level, message = DiagnosticStatus.WARN, f"faults: {self.faults.describe_active()}"
        if self.plant.drop_weight_released:
            level, message = DiagnosticStatus.WARN, message + "; drop weight released"
        status = diagnostic_status("vbs: plant", level, message, (
            ("faults", self.faults.describe_active()),
            ("sim_time_s", f"{self.t_s:.2f}"),
            ("real_time_factor", f"{self.t_s / wall:.2f}" if wall > 0 else "nan"),
            ("lockstep_timeouts", self.lockstep_timeouts),
            ("rejected_commands", self.uno.rejected_commands),
            ("depth_m", f"{self.plant.state.depth_m:.3f}"),
            ("drop_weight_released", self.plant.drop_weight_released),
            ("drop_weight_release_t_s", f"{self.plant.state.drop_weight_release_t_s:.2f}")),
            hardware_id="vbs_sim")
        self.diag_pub.publish(DiagnosticArray(header=header, status=[status]))

    def stop(self):
        self.running = False
        with self.answered:
            self.answered.notify_all()

    def destroy_node(self):
        if hasattr(self, "answered"):   # constructed far enough to have started anything
            self.stop()
            thread = getattr(self, "thread", None)
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=2.0)   # not mid-publish while the node goes
        super().destroy_node()


def main() -> int:
    """Run the plant until Ctrl-C (vbs_drivers' HIL plant runs its subclass the same way)."""
    return run_node(PlantNode)


if __name__ == "__main__":
    sys.exit(main())
