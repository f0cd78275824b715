# Solenoid valve command (12 V DC valves; true = energised = open).
std_msgs/Header header
bool fill_valve_open           # sea inlet path into the tank
bool drain_valve_open          # tank outlet path to the sea
