# Status of the depth controller, published at its control rate.
std_msgs/Header header
string strategy                # controller strategy name (e.g. "cascaded_pid")
uint8 mode                     # SetMode.Request.MODE_*
float64 setpoint_depth_m       # [m] commanded goal depth
float64 reference_depth_m      # [m] smoothed reference trajectory depth now
float64 reference_velocity_mps # [m/s] reference heave velocity now
float64 estimated_depth_m      # [m] estimator depth
float64 estimated_velocity_mps # [m/s] estimator heave velocity
float64 estimated_net_buoyancy_kg  # [kg] estimator dB
float64 depth_error_m          # [m] estimated depth - setpoint
float64 commanded_rate_kg_s    # [kg/s] ballast rate asked of the driver
bool saturated                 # command clipped by a limit (anti-windup active)
string phase                   # "idle" | "transit" | "hold" | "brake" | "safe"
uint8 energy_mode              # GoToDepth goal ENERGY_MODE_* in force
float64 no_return_depth_m      # [m] below this depth draining could no longer stop the present excess mass (inf when light)
float64 no_return_margin_m     # [m] no_return_depth_m - estimated depth
