# What the driver is applying to the pump and valves now, with its electrical estimate.
std_msgs/Header header
int8 pump_direction            # PumpCommand.DIRECTION_*
float64 pump_voltage_v         # [V] commanded pump voltage (0 = off)
float64 pump_power_w           # [W] estimated electrical power of the pump (profile model)
float64 pump_energy_j          # [J] estimated pump electrical energy since the driver started
bool fill_valve_open
bool drain_valve_open
bool failsafe_active           # a driver failsafe is in force (its reason below)
string failsafe_reason         # "" or why: stale_commands, depth_stale, depth_frozen, depth_jump,
                               # depth_out_of_range, pump_no_flow, ... (vbs_drivers README)
string limited_by              # "" or the limit/interlock that changed the last command
uint32 rejected_commands       # ballast commands refused (out of range, NaN) since start
uint8 uno_autonomy_state       # UnoTelemetry.AUTONOMY_* reported by the Uno (firmware or sim twin)
uint8 uno_guard_level          # UnoTelemetry.GUARD_*
bool pulse_active              # a timed pulse is running
uint32 last_step_id            # BallastCommand.step_id of the last MODE_MASS_STEP carried out
float64 last_step_mass_kg      # [kg] water mass that step moved (model estimate), + fills
uint32 pulses_started          # timed pulses the driver started: steps, the drain path's proof
                               # and its refill (a new number: a new pulse, described below)
float64 pulse_mass_kg          # [kg] the water the last pulse moves (model estimate), + fills
builtin_interfaces/Time pulse_flow_start  # when its water starts to flow (a valve pulse's
                               # opening; a pump pulse's pump, after its valve settles)
float64 pulse_flow_duration_s  # [s] how long its water flows
string command_source          # the node whose ballast commands the driver obeys ("" = none yet)
float64 no_return_margin_m     # [m] depth margin above the no-return depth for the present ballast (inf when light)
bool drop_weight_released      # the drop weight is gone (the driver released it, or the Uno reports it released)
string drop_weight_reason      # "" or why: dead_drain, tank_flooding, no_return, operator, uno_<DropWeight name>
