# Solenoid valve command (12 V DC valves; true = energised = open).
std_msgs/Header header
bool fill_valve_open           # sea inlet path into the tank
bool drain_valve_open          # tank outlet path to the sea
uint32 pulse_ms                # [ms] 0: hold this state. > 0: a timed valve pulse of the one valve set open
                               # (pump off), closed by the Uno after pulse_ms. Sent with an idle PumpCommand.
bool release_drop_weight       # release the drop weight (irreversible: the Uno latches it; protocol 3 D).
                               # The driver sets it on every command once it has decided to release.
