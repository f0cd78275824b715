"""The driver node's parameters: one table, no ROS. Default, unit, allowed range and meaning
of each; the ``limits.*`` entries are ``vbs_drivers.limits.AllocatorTuning``'s fields (their
ranges are stated there, once). The node declares this table, the launcher checks a graph's
values against it before it starts anything, and the README's table is generated from it.
Physics limits (pump 9-14 V, 6.8 bar, rated depth 60 m, tank capacity and fill-fraction
limits, sea water density) come from the vbs_sim profile named by ``profile``.
"""
from __future__ import annotations

from typing import Any

from vbs_sim.calibration import DEFAULT_CALIBRATION_FILE
from vbs_sim.parameters import ParameterError, ParamSpec, specs_of
from vbs_sim.profile import DEFAULT_PROFILE

from vbs_drivers.drop_weight_policy import DropWeightConfig
from vbs_drivers.failsafes import FailsafeConfig
from vbs_drivers.limits import AllocatorTuning
from vbs_drivers.pump_proof import PumpProofConfig
from vbs_drivers.recovery import NoReturnConfig
from vbs_drivers.telemetry import (
    CONVERSION_BIN_CENTRE,
    CONVERSIONS,
    INITIAL_AT_DRIVER_START,
    INITIAL_AT_UNO_BOOT,
)

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("backend", "sim", choices=("sim", "serial"), doc="actuator/sensor backend"),
    ParamSpec("autostart", True,
              doc="configure and activate by itself at start; false: a lifecycle manager "
                  "drives the transitions (configure, activate)"),
    ParamSpec("profile", DEFAULT_PROFILE, doc="vbs_sim profile name or YAML path"),
    ParamSpec("frame_id", "odom", doc="frame of the depth pose (REP-103 ENU, z = -depth)"),
    ParamSpec("port", "/dev/ttyACM0", doc="serial backend: device (a real Uno or a pty)"),
    ParamSpec("baud", 115200, "bit/s", 1200, 2_000_000, doc="serial backend"),
    ParamSpec("calibration_file", "",
              doc=f"calibration YAML; '' = {DEFAULT_CALIBRATION_FILE}"),
    ParamSpec("command_timeout_s", 1.0, "s", 0.05, 60.0,
              doc="ballast command stale after this (telemetry time)"),
    ParamSpec("failsafe_action", "drain", choices=("hold", "drain"),
              doc="when stale: hold (pump off, valves closed) or drain (rise)"),
    ParamSpec("initial_water_mass_kg", -1.0, "kg", -1.0, 1.0e4,
              doc="tank water when the Uno booted (initial_water_at); < 0: the profile's "
                  "(neutral) value"),
    ParamSpec("initial_water_at", INITIAL_AT_UNO_BOOT,
              choices=(INITIAL_AT_UNO_BOOT, INITIAL_AT_DRIVER_START),
              doc="uno_boot: water = initial + the Uno's signed net_flow_pulses x pulse mass "
                  "(a respawned driver recovers); driver_start: initial = the tank now"),
    ParamSpec("adc_conversion", CONVERSION_BIN_CENTRE, choices=CONVERSIONS,
              doc="counts -> V: bin_centre (c + 0.5) Vref/1024, unbiased; eq9: 5/1023 c"),
    ParamSpec("initial_water_mass_std_kg", 0.05, "kg", 0.0, 10.0,
              doc="1-sigma of that initial value"),
    ParamSpec("flow_pulse_sigma_fraction", 0.05, "-", 0.0, 1.0,
              doc="1-sigma error of one flow pulse, fraction of its volume"),
    ParamSpec("pose_unknown_variance", 1.0e6, "m^2 or rad^2", 1.0, 1.0e12,
              doc="covariance of the pose axes not measured"),
    ParamSpec("diagnostics_period_s", 1.0, "s", 0.05, 60.0,
              doc="/diagnostics publication period (telemetry time)"),
    ParamSpec("link_timeout_s", 1.0, "s, wall", 0.05, 60.0,
              doc="without telemetry for this long the link is stale"),
    *specs_of(AllocatorTuning, "limits."),
    *specs_of(FailsafeConfig, "failsafe."),
    *specs_of(NoReturnConfig, "no_return."),
    *specs_of(PumpProofConfig, "pump_proof."),
    *specs_of(DropWeightConfig, "drop_weight."),
    ParamSpec("serial.banner_timeout_s", 5.0, "s", 0.1, 60.0,
              doc="wait for the firmware's ready banner (the Uno resets on open)"),
    ParamSpec("serial.response_timeout_s", 0.5, "s", 0.01, 10.0,
              doc="wait for the ACK/NAK of one command"),
    ParamSpec("serial.heartbeat_period_s", 0.5, "s", 0.05, 30.0,
              doc="keep the firmware watchdog fed when nothing changes"),
    ParamSpec("serial.watchdog_ms", 2000, "ms", 200, 60000,
              doc="firmware failsafe timeout set after the banner"),
    ParamSpec("serial.telemetry_period_ms", 100, "ms", 20, 10000,
              doc="firmware telemetry period"),
    ParamSpec("serial.reconnect_initial_s", 0.2, "s", 0.01, 60.0,
              doc="first reconnect delay after the port vanished"),
    ParamSpec("serial.reconnect_max_s", 5.0, "s", 0.01, 600.0,
              doc="reconnect delay cap (doubling backoff); >= reconnect_initial_s"),
    ParamSpec("calibration.pressure_zero_duration_s", 2.0, "s", 0.1, 600.0,
              doc="surface sampling time for V_offset"),
    ParamSpec("calibration.flow_pulses_duration_s", 30.0, "s", 0.1, 3600.0,
              doc="pump run for the known volume (fill, 12 V)"),
    ParamSpec("calibration.pump_curve_voltages_v", [9.0, 10.0, 11.0, 12.0, 13.0, 14.0], "V",
              0.0, 24.0, doc="steps of Fig. 6a, within the pump's 9-14 V"),
    ParamSpec("calibration.pump_curve_step_s", 5.0, "s", 0.1, 600.0,
              doc="measuring time per voltage step"),
    ParamSpec("calibration.pump_curve_settle_s", 1.0, "s", 0.0, 60.0,
              doc="discarded start of each step; < pump_curve_step_s"),
    ParamSpec("calibration.timeout_margin_s", 30.0, "s, wall", 1.0, 3600.0,
              doc="time allowed beyond the procedure's length"),
)


def _reconnect_delays(values: dict[str, Any]) -> None:
    if values["serial.reconnect_initial_s"] > values["serial.reconnect_max_s"]:
        raise ParameterError(
            f"serial.reconnect_initial_s = {values['serial.reconnect_initial_s']} [s] must not "
            f"exceed serial.reconnect_max_s = {values['serial.reconnect_max_s']} [s]")


def _pump_curve_timing(values: dict[str, Any]) -> None:
    if values["calibration.pump_curve_settle_s"] >= values["calibration.pump_curve_step_s"]:
        raise ParameterError(
            f"calibration.pump_curve_settle_s = {values['calibration.pump_curve_settle_s']} [s] "
            f"must be below calibration.pump_curve_step_s = "
            f"{values['calibration.pump_curve_step_s']} [s]")


CHECKS = (_reconnect_delays, _pump_curve_timing)
