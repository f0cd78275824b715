"""The HIL plant node's parameters: the plant's table (vbs_sim.nodes.plant_params) and the
emulator's own. No ROS (the launcher checks a graph's values against it)."""
from __future__ import annotations

from vbs_sim.nodes import plant_params
from vbs_sim.parameters import ParamSpec

OWN: tuple[ParamSpec, ...] = (
    ParamSpec("pty_link", "",
              doc="path of a symlink to create to the emulator's pty (the driver's port); "
                  "'' = none"),
    ParamSpec("emulator_build", True,
              doc="run make for the firmware and the harness first (incremental)"),
    ParamSpec("emulator_report_ms", 100, "ms, simulated", 0, 10000,
              doc="periodic pin-state lines of the harness (also sent on change)"),
    ParamSpec("emulator_log", "", doc="file for the harness's stderr; '' = discard"),
    ParamSpec("boot_delay_s", 0.5, "s, wall", -1.0, 60.0,
              doc="boot the firmware this long after the driver's command publishers appear; "
                  "< 0: boot at start"),
    ParamSpec("boot_timeout_s", 30.0, "s, wall", 0.0, 600.0,
              doc="boot anyway if no driver appeared by then"),
    ParamSpec("cosim_rate_hz", 50.0, "Hz, wall", 1.0, 200.0,
              doc="the plant and the emulated board meet this often: the plant takes the "
                  "pins' timing and puts its sensors (A0, the flow pulses on D2) on the pins; "
                  "what the firmware reads is up to a tick old (the plant publishes at "
                  "telemetry_rate_hz)"),
    ParamSpec("realtime_warn_ratio", 0.9, "-", 0.0, 1.0,
              doc="emulator simulated/wall time ratio over its window below which "
                  "diagnostics warn"),
)
PARAMETERS: tuple[ParamSpec, ...] = plant_params.PARAMETERS + OWN
# [s] a mass step's command to its pulse in the plant (the landing steps of the default
# dive: the controller's BallastCommand stamp to the flow's start on the plant's tank,
# 0.027-0.033 s in s21_hil1-4, with 10 Hz and 50 Hz ticks alike); the launcher gives it to
# the controller (hold.step_latency_s) for the landing's timing
STEP_LATENCY_S = 0.03
CHECKS = plant_params.CHECKS
# [s] the firmware's flow count lags the plant's water by this in a flow (20 ms ticks, the
# telemetry frame's timing: count - water against the flow fitted per 20 s window in the
# default dive, median 0.035-0.039 s, s21_hil2/3; 0.114 s with 10 Hz ticks); the launcher
# gives it to the controller (count_latency_s)
COUNT_LATENCY_S = 0.04
