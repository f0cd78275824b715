# A GoToDepth goal's life on a plain topic (controller/goals): recordings and tools that
# leave the action's hidden topics out still see every goal, its timing and its energy.
std_msgs/Header header
string goal_id                 # the action goal's UUID as 32 hex digits
uint8 EVENT_ACCEPTED = 0
uint8 EVENT_ARRIVED = 1        # first time within tolerance
uint8 EVENT_SUCCEEDED = 2
uint8 EVENT_ABORTED = 3        # timed out or refused while running
uint8 EVENT_CANCELED = 4       # the vehicle brakes and holds where it comes to rest
uint8 EVENT_PREEMPTED = 5      # a newer goal took over
uint8 event
float64 target_depth_m         # [m]
float64 tolerance_m            # [m]
float64 hold_time_s            # [s]
uint8 energy_mode              # GoToDepth goal ENERGY_MODE_* in force
builtin_interfaces/Time start_stamp
builtin_interfaces/Time arrival_stamp  # zero until arrived
float64 start_depth_m          # [m]
float64 depth_m                # [m] estimated depth at this event
float64 overshoot_m            # [m] so far, past the target in the travel direction
float64 pump_energy_j          # [J] since the goal started
float64 energy_eq19_j          # [J] eq. 19 minimum for this leg (real pump curve)
float64 energy_eq20_j          # [J] eq. 20 propeller baseline for this leg
string message
