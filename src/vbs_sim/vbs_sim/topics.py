"""Names of the topics, services and actions of the VBS graph: the one definition that the
nodes, the launcher, the recorder's tests and the README table use.

All names but ``/clock`` and ``/diagnostics`` are relative, so the launcher puts the graph
under a namespace (``/vbs`` by default) and two vehicles can share a ROS domain.
"""

# driver -> plant (sim backend) / the Uno (serial backend)
PUMP_COMMAND = "pump/command"            # vbs_interfaces/PumpCommand
VALVE_COMMAND = "valves/command"         # vbs_interfaces/ValveCommand
# plant (sim backend) or serial backend -> driver and recorder
UNO_TELEMETRY = "uno/telemetry"          # vbs_interfaces/UnoTelemetry, raw counts
# plant ground truth (analysis only; a real vehicle has none)
PLANT_PRESSURE = "plant/pressure"        # sensor_msgs/FluidPressure, absolute Pa at the port
PLANT_STATE = "plant/state"              # vbs_interfaces/VehicleState
PLANT_TANK = "plant/tank"                # vbs_interfaces/TankState
# controller -> driver
BALLAST_COMMAND = "ballast/command"      # vbs_interfaces/BallastCommand
# driver -> controller and other stacks (engineering units)
PRESSURE = "pressure"                    # sensor_msgs/FluidPressure, absolute Pa
DEPTH = "depth"                          # geometry_msgs/PoseWithCovarianceStamped, z = -depth
TANK = "tank"                            # vbs_interfaces/TankState from the flow sensor
ACTUATOR_STATE = "actuators/state"       # vbs_interfaces/ActuatorState, applied + est. energy
# controller
CONTROLLER_STATUS = "controller/status"  # vbs_interfaces/ControllerStatus
CONTROLLER_GOALS = "controller/goals"    # vbs_interfaces/GoalEvent, every GoToDepth goal's life
DEPTH_SETPOINT = "depth_setpoint"        # std_msgs/Float64 [m], + down
SET_MODE = "set_mode"                    # vbs_interfaces/srv/SetMode
EMERGENCY_SURFACE = "emergency_surface"  # std_srvs/srv/Trigger
GO_TO_DEPTH = "go_to_depth"              # vbs_interfaces/action/GoToDepth
# driver
CALIBRATE = "calibrate"                  # vbs_interfaces/srv/Calibrate
CLEAR_FAILSAFE = "clear_failsafe"        # std_srvs/srv/Trigger: release latched failsafes
RELEASE_DROP_WEIGHT = "release_drop_weight"   # std_srvs/srv/Trigger: drop the weight (for good)
# actuator-level interface of the driver (stacks with their own depth loop)
BALLAST_PERCENT_COMMAND = "ballast/percent_command"      # std_msgs/Float64, 0-100 %, 50 neutral
BALLAST_WATER_SETPOINT = "ballast/water_mass_setpoint"   # std_msgs/Float64 [kg] tank water
BALLAST_PERCENT = "ballast/percent"      # std_msgs/Float64: the tank's water on that scale
# global
DIAGNOSTICS = "/diagnostics"             # diagnostic_msgs/DiagnosticArray
CLOCK = "/clock"                         # rosgraph_msgs/Clock, when the plant drives sim time

DEFAULT_NAMESPACE = "/vbs"

# node names other nodes look for in the graph
RECORDER_NODE = "recorder"               # the plant's lockstep waits for its subscriptions
