# Pump command from the driver to the plant (sim) or the Uno (serial).
std_msgs/Header header

int8 DIRECTION_OFF = 0
int8 DIRECTION_FILL = 1        # sea -> tank (vehicle gets heavier)
int8 DIRECTION_DRAIN = -1      # tank -> sea (vehicle gets lighter)
int8 direction

float64 voltage_v              # [V] pump supply voltage; 0 when off, else within 9-14 V
