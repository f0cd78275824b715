# Pump command from the driver to the plant (sim) or the Uno (serial).
std_msgs/Header header

int8 DIRECTION_OFF = 0
int8 DIRECTION_FILL = 1        # sea -> tank (vehicle gets heavier)
int8 DIRECTION_DRAIN = -1      # tank -> sea (vehicle gets lighter)
int8 direction

float64 voltage_v              # [V] pump supply voltage; 0 when off, else within 9-14 V
uint32 pulse_ms                # [ms] 0: run until the next command. > 0: a timed pump pulse: the Uno opens
                               # this direction's valve, settles, runs the pump pulse_ms at voltage_v,
                               # stops, settles and closes. Sent with an idle ValveCommand; an idle
                               # command (pump off / valves closed) does not cancel a running pulse.
