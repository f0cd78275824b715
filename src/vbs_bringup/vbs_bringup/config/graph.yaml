# Parameters of the whole graph, in the ROS 2 params-file format (what `--params-file`
# takes). The launcher adds the time mode, the run's file paths and command-line
# overrides, and writes the merged file into the run folder (runs/<run>/params.yaml).
/**:
  ros__parameters:
    profile: standalone_vbs        # vbs_sim profile shared by every node (Table 2 VBS)

/**/plant:
  ros__parameters:
    telemetry_rate_hz: 10.0        # [Hz] rate of the simulated Uno's telemetry frames
    physics_dt_s: 0.01             # [s] fixed RK4 step of the heave/tank model
    initial_depth_m: 0.0           # [m] start depth, + down
    lockstep_timeout_s: 2.0        # [s, wall] max wait for the driver's answer per tick

/**/driver:
  ros__parameters:
    backend: sim                   # sim | serial

/**/depth_controller:
  ros__parameters:
    strategy: cascaded_pid         # see vbs_control/README.md

/**/recorder:
  ros__parameters:
    include_hidden: true           # also record action feedback/status topics
