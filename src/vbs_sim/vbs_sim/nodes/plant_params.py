"""The plant node's parameters: one table, no ROS (the node declares it, the launcher checks
a graph's values against it before it starts anything, the README's table is generated
from it)."""
from __future__ import annotations

from vbs_uno.board import PUMP_MV_MAX
from vbs_uno.protocol import SAMPLE_COUNT_MAX, SAMPLE_COUNT_MIN, WATCHDOG_MS_MAX, WATCHDOG_MS_MIN

from vbs_sim.parameters import ParamSpec
from vbs_sim.profile import DEFAULT_PROFILE
from vbs_sim.simulated_uno import MS_PER_S, MV_PER_V, UnoConfig

UNO = UnoConfig()   # the firmware's numbers, from vbs_uno.board and .protocol

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("profile", DEFAULT_PROFILE, doc="vbs_sim vehicle profile name or YAML path"),
    ParamSpec("telemetry_rate_hz", 10.0, "Hz", 1.0, 100.0, doc="Uno telemetry frames"),
    ParamSpec("physics_dt_s", 0.01, "s", 1e-4, 0.1,
              doc="RK4 step (divides the telemetry period)"),
    ParamSpec("initial_depth_m", 0.0, "m", -0.5, 200.0, doc="start depth, + down"),
    ParamSpec("initial_water_mass_kg", -1.0, "kg", -1.0, 100.0,
              doc="start tank water; < 0: the profile's (neutral)"),
    ParamSpec("seed", -1, "-", -1, 2**31 - 1, doc="sensor noise seed; < 0: random"),
    ParamSpec("publish_clock", False,
              doc="drive simulated time on /clock (else wall-clock real time)"),
    ParamSpec("lockstep", False,
              doc="with publish_clock: wait for the driver's answer to each frame"),
    ParamSpec("lockstep_timeout_s", 1.0, "s, wall", 0.01, 60.0,
              doc="max wait for the answer before stepping on (below the driver's "
                  "failsafe.depth_stale_s, 2 s: one lost answer must not pause the "
                  "telemetry long enough to latch depth_stale)"),
    ParamSpec("startup_timeout_s", 60.0, "s, wall", 0.0, 600.0,
              doc="lockstep: wait this long for the driver to appear"),
    ParamSpec("lockstep_wait_recorder", False,
              doc="lockstep: before the first frame also wait (within startup_timeout_s) "
                  "until the recorder subscribes to /clock and the plant's and driver's "
                  "topics, so that the bag holds the run from t = 0"),
    ParamSpec("real_time_factor", 0.0, "-", 0.0, 1000.0,
              doc="sim time without lockstep: sim/wall speed; 0 = as fast as possible"),
    ParamSpec("diagnostics_period_s", 1.0, "s", 0.1, 60.0, doc="/diagnostics period"),
    ParamSpec("uno_oversample", UNO.oversample, "-", SAMPLE_COUNT_MIN, SAMPLE_COUNT_MAX,
              doc="analogRead samples averaged per frame (firmware OVERSAMPLE)"),
    ParamSpec("uno_pump_supply_v", UNO.pump_supply_v, "V", PUMP_MV_MAX / MV_PER_V, 30.0,
              doc="battery behind the pump PWM driver (>= the firmware's top pump voltage)"),
    ParamSpec("uno_watchdog_s", UNO.watchdog_s, "s", WATCHDOG_MS_MIN / MS_PER_S,
              WATCHDOG_MS_MAX / MS_PER_S,
              doc="firmware link-loss drain after this long without a valid command"),
    ParamSpec("faults_file", "", doc="YAML file whose 'faults:' list is the hardware fault "
                                     "schedule (a mission file; vbs_sim.faults); '' = none"),
)
CHECKS = ()
