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
# Firmware autonomy (protocol 2, docs/protocol.md): what the firmware does on its own.
uint8 AUTONOMY_HOST = 0            # host commands in force
uint8 AUTONOMY_LINK_LOSS_DRAIN = 1 # no valid host command for the watchdog time: pump drains at full voltage until the surface
uint8 AUTONOMY_GUARD_DRAIN = 2     # own A0 reading past the critical depth: pump drains whatever the host says
uint8 AUTONOMY_SAFE_HOLD = 3       # an autonomous drain ended (surface reached or tank empty): pump off, valves closed
uint8 autonomy_state               # failsafe_active == (autonomy_state != AUTONOMY_HOST)
uint8 GUARD_OK = 0
uint8 GUARD_WARNING = 1            # own reading past the warning depth (persistence filtered)
uint8 GUARD_CRITICAL = 2           # own reading past the critical depth (persistence filtered)
uint8 guard_level
uint8 PULSE_NONE = 0
uint8 PULSE_VALVE = 1              # a timed valve pulse is running
uint8 PULSE_PUMP = 2               # a timed pump pulse (with its valve settle phases) is running
uint8 pulse_state
int32 net_flow_pulses              # [pulses] signed since boot: + while the fill path is open, - while the drain path is
# The drop weight (protocol 3): the Uno's release latch, and why it let go.
uint8 DROP_WEIGHT_ATTACHED = 0
uint8 DROP_WEIGHT_HOST = 1         # released by the host's command
uint8 DROP_WEIGHT_DEPTH = 2        # released by the firmware: own reading past its release depth
uint8 DROP_WEIGHT_GUARD_DRAIN = 3  # released by the firmware: its guard drain ran and the vehicle did not rise
uint8 drop_weight_state
