# Parameters of the depth controller (vbs_control), shared by the node
# (vbs_control.nodes.depth_controller_node) and the library (make_controller, the bench).
# Units in the names or comments; allowed ranges in [brackets]. Gains are NOT here: they are
# derived from the vehicle model (mass, added mass, drag, pump rate) - see README.md.
depth_controller:
  ros__parameters:
    strategy: cascaded_pid            # cascaded_pid | sliding_mode (the node's `strategy` parameter)
    period_s: 0.1                     # [s] nominal control period (first step) [0.01, 2]
    linear_distance_m: 1.0            # [m] depth error that saturates the pump: sets the bandwidth [0.05, 20]
    min_depth_m: 0.0                  # [m] shallowest setpoint [0, 100]
    floor_depth_m: 0.0                # [m] sea floor; 0 = none (profile sea.floor_depth_m also used) [0, 12000]
    floor_margin_m: 2.0               # [m] deepest setpoint this far above the floor [0, 100]
    on_fraction: 0.6                  # [-] pump on above this fraction of the 9 V flow [0, 1]
    off_fraction: 0.3                 # [-] pump off below this fraction (hysteresis) [0, 1]
    min_dwell_s: 1.0                  # [s] minimum pump-off time before a small (< 9 V flow) pulse [0, 60]
    resync_error_m: 3.0               # [m] reference re-synced to the estimate beyond this error [0.5, 100]
    hold_band_m: 0.5                  # [m] phase "hold" when the reference is this close to the setpoint [0.01, 10]
    tank_margin_kg: 0.05              # [kg] stay this far from the tank empty/full limits [0, 1]
    reference.rate_fraction: 0.9      # [-] share of the pump's max rate the reference uses (0, 1]
    reference.braking_fraction: 0.8   # [-] share of that rate the braking curve assumes (0, 1]
    reference.buoyancy_fraction: 0.9  # [-] share of the tank's dB range the reference uses (0, 1]
    reference.linear_distance_m: 0.3  # [m] depth error that saturates the reference's own loop [0.01, 20]
    reference.max_speed_mps: 0.0      # [m/s] speed cap; 0 = only the dB limit [0, 5]
    reference.substeps: 1             # [-] integration substeps per period [1, 50]
    reference.braking_steps: 8        # [-] steps of the braking-distance integral [2, 200]
    cascaded_pid.integral_velocity_limit_mps: 0.05  # [m/s] clamp of the integral's share of w_cmd [0, 1]
    cascaded_pid.bandwidth_scale: 1.0               # [-] multiplies the model-derived bandwidth [0.05, 5]
    sliding_mode.robust_fraction: 0.5               # [-] reaching jerk / pump jerk g u_max/(m+m_a) (0, 2]
    sliding_mode.bandwidth_scale: 1.0               # [-] multiplies the model-derived bandwidth [0.05, 5]
    estimator.accel_noise_mps2: 2.0e-3              # [m/s^2] unmodelled heave acceleration (0, 1]
    estimator.rate_noise_frac: 0.05                 # [-] flow-rate error fraction (0, 1]
    estimator.rate_noise_kgps: 5.0e-4               # [kg/s] flow-rate error floor (0, 0.1]
    estimator.bias_walk_kg_per_sqrt_s: 2.0e-3       # [kg/sqrt(s)] random walk of the buoyancy bias (0, 1]
    estimator.initial_bias_var_kg2: 0.25            # [kg^2] prior variance of the buoyancy bias (0, 10]
