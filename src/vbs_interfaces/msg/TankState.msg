# State of the ballast tank (air cushion by Boyle's law, paper eq. 3-4).
std_msgs/Header header
float64 water_mass_kg          # [kg] water in the tank
float64 water_volume_m3        # [m^3] water in the tank
float64 fill_fraction          # [-] water volume / inner volume, 0..1
float64 inner_volume_m3        # [m^3] V_inner of the tank
float64 air_pressure_pa        # [Pa] absolute pressure of the air cushion
float64 water_mass_variance_kg2  # [kg^2] variance of water_mass_kg (0 for ground truth)
bool relief_valve_open         # pressure relief valve venting
bool at_empty_limit            # water at the lower fill limit
bool at_full_limit             # water at the upper fill limit (volumetric efficiency)
