# What the depth controller asks of the ballast system. The driver turns it into pump
# and valve commands, enforcing the hardware limits and interlocks.
std_msgs/Header header

uint8 MODE_IDLE = 0            # pump off, both valves closed: ballast is held
uint8 MODE_RATE = 1            # move water at rate_kg_s (positive = fill = heavier)
uint8 MODE_TARGET_MASS = 2     # move water until the tank holds target_water_mass_kg
uint8 MODE_EMERGENCY_SURFACE = 3  # drain everything as fast as possible, then hold
uint8 mode

float64 rate_kg_s              # [kg/s] signed water mass rate for MODE_RATE; + fills
float64 target_water_mass_kg   # [kg] tank water mass wanted for MODE_TARGET_MASS
