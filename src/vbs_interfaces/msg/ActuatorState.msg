# What the driver is applying to the pump and valves now, with its electrical estimate.
std_msgs/Header header
int8 pump_direction            # PumpCommand.DIRECTION_*
float64 pump_voltage_v         # [V] commanded pump voltage (0 = off)
float64 pump_power_w           # [W] estimated electrical power of the pump (profile model)
float64 pump_energy_j          # [J] estimated pump electrical energy since the driver started
bool fill_valve_open
bool drain_valve_open
bool failsafe_active           # driver failsafe (stale ballast commands) in force
string limited_by              # "" or the limit/interlock that changed the last command
uint32 rejected_commands       # ballast commands refused (out of range, NaN) since start
