# Heave state of the vehicle (paper eq. 13-18). Depth is positive down (NED sense);
# for REP-103 consumers the driver also publishes a pose with z = -depth.
std_msgs/Header header
float64 depth_m                # [m] depth of the pressure port below the surface, + down
float64 heave_velocity_mps     # [m/s] d(depth)/dt, + down
float64 heave_acceleration_mps2  # [m/s^2]
float64 net_buoyancy_kg        # [kg] dB = m - rho V_di (eq. 14); + means heavy (sinks)
float64 total_mass_kg          # [kg] dry mass + ballast water
float64 water_density_kgpm3    # [kg/m^3] density of the water at this depth
float64 sea_pressure_pa        # [Pa] absolute ambient pressure at depth
float64 pump_power_w           # [W] electrical power drawn by the pump
float64 pump_energy_j          # [J] pump electrical energy since start
float64 valve_energy_j         # [J] solenoid valve energy since start
bool on_surface                # partially emerged / floating at the surface
bool on_floor                  # resting on the sea floor
bool drop_weight_released      # ground truth: the drop weight has been released (its mass and volume gone)
