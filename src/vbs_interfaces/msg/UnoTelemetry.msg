# Raw telemetry as the Arduino Uno reports it (no unit conversion: the driver does that,
# paper eq. 8-11, so sim and hardware share one conversion path).
std_msgs/Header header
uint32 seq                     # telemetry frame counter
uint32 uno_time_ms             # [ms] millis() on the board
float64 pressure_adc           # [counts] mean of the oversampled analogRead(A0), 0..1023
uint16 pressure_adc_samples    # number of 10-bit samples averaged into pressure_adc
uint32 flow_pulses             # [pulses] cumulative hall-sensor pulses since boot
uint8 pump_pwm                 # [0..255] PWM compare value on the pump driver pin
int8 pump_direction            # PumpCommand.DIRECTION_*
bool fill_valve_open
bool drain_valve_open
bool failsafe_active           # firmware watchdog has taken over
uint32 rejected_commands       # commands the firmware refused since boot
