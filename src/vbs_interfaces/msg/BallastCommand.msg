# What the depth controller asks of the ballast system. The driver turns it into pump
# and valve commands, enforcing the hardware limits and interlocks.
std_msgs/Header header

uint8 MODE_IDLE = 0            # pump off, both valves closed: ballast is held
uint8 MODE_RATE = 1            # move water at rate_kg_s (positive = fill = heavier)
uint8 MODE_TARGET_MASS = 2     # move water until the tank holds target_water_mass_kg
uint8 MODE_EMERGENCY_SURFACE = 3  # drain everything as fast as possible, then hold
uint8 MODE_MASS_STEP = 4       # move mass_step_kg once (a timed pulse), then hold; once per new step_id
uint8 mode

float64 rate_kg_s              # [kg/s] signed water mass rate for MODE_RATE; + fills
float64 target_water_mass_kg   # [kg] tank water mass wanted for MODE_TARGET_MASS
float64 mass_step_kg           # [kg] signed water mass to move for MODE_MASS_STEP; + fills
uint32 step_id                 # MODE_MASS_STEP: a new id asks for a new step (repeats are held, not redone)
string source                  # fully qualified name of the publishing node: the driver obeys one source
                               # (MODE_EMERGENCY_SURFACE from any source is obeyed)
