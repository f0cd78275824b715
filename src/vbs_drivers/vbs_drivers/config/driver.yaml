# Parameters of the VBS driver node (vbs_drivers.nodes.driver_node), with their defaults.
# Units in the names or comments; allowed ranges in [brackets]. The node declares every
# parameter with these defaults and the ranges of vbs_drivers/driver_params.py, and refuses
# to start (naming the parameter) when a value is outside its range.
# Physics limits (pump 9-14 V, 6.8 bar, rated depth 60 m, tank capacity and fill-fraction
# limits, sea water density) come from the vbs_sim profile named by `profile`.
driver:
  ros__parameters:
    backend: sim                  # sim | serial
    profile: standalone_vbs       # vbs_sim profile name or path to a profile YAML
    frame_id: odom                # frame of the depth pose (REP-103 ENU, z = -depth)
    port: /dev/ttyACM0            # serial backend: device (a real Uno or a pty)
    baud: 115200                  # [bit/s] serial backend [1200, 2000000]
    calibration_file: ""          # YAML calibration file; "" = ~/.config/vbs/calibration.yaml
    command_timeout_s: 1.0        # [s] ballast command stale after this (telemetry time) [0.05, 60]
    failsafe_action: drain        # when stale: hold (pump off, valves closed) | drain (rise)
    initial_water_mass_kg: -1.0   # [kg] tank water at start; < 0: the profile's (neutral) value
    initial_water_mass_std_kg: 0.05   # [kg] 1-sigma of that initial value [0, 10]
    flow_pulse_sigma_fraction: 0.05   # [-] 1-sigma error of one flow pulse, fraction of its volume [0, 1]
    pose_unknown_variance: 1.0e+6 # [m^2 or rad^2] covariance of the pose axes not measured [1, 1e12]
    diagnostics_period_s: 1.0     # [s] /diagnostics publication period (telemetry time) [0.05, 60]
    link_timeout_s: 1.0           # [s] wall time without telemetry before the link is stale [0.05, 60]
    limits:
      max_rate_command_kg_s: 0.5        # [kg/s] |rate| above this is refused as malformed [1e-6, 100]
      valve_settle_s: 0.05              # [s] valve open -> pump start and pump stop -> valve close [0, 10]
      min_flow_deadband_fraction: 0.5   # [-] under this fraction of the 9 V flow the pump stays off [0, 1]
      target_mass_tolerance_kg: 0.01    # [kg] TARGET_MASS holds within this of the target [0, 10]
      target_mass_time_constant_s: 2.0  # [s] TARGET_MASS rate = error / this, then clipped [1e-3, 1000]
    serial:
      banner_timeout_s: 5.0       # [s] wait for the firmware's ready banner (Uno resets on open) [0.1, 60]
      response_timeout_s: 0.5     # [s] wait for the ACK/NAK of one command [0.01, 10]
      heartbeat_period_s: 0.5     # [s] keep the firmware watchdog fed when nothing changes [0.05, 30]
      watchdog_ms: 2000           # [ms] firmware failsafe timeout set after the banner [200, 60000]
      telemetry_period_ms: 100    # [ms] firmware telemetry period [20, 10000]
      reconnect_initial_s: 0.2    # [s] first reconnect delay after the port vanished [0.01, 60]
      reconnect_max_s: 5.0        # [s] reconnect delay cap (doubling backoff) [0.01, 600]
    calibration:
      pressure_zero_duration_s: 2.0     # [s] surface sampling time for V_offset [0.1, 600]
      flow_pulses_duration_s: 30.0      # [s] pump run for the known volume (fill, 12 V) [0.1, 3600]
      pump_curve_voltages_v: [9.0, 10.0, 11.0, 12.0, 13.0, 14.0]  # [V] steps of Fig. 6a, within 9-14 V
      pump_curve_step_s: 5.0            # [s] measuring time per voltage step [0.1, 600]
      pump_curve_settle_s: 1.0          # [s] discarded start of each step [0, 60]
      timeout_margin_s: 30.0            # [s] wall time allowed beyond the procedure's length [1, 3600]
