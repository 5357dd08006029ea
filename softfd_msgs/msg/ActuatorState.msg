# What the actuators really do, as reported by `fem_sim` or `arduino_bridge`
# on `actuator_state`. This is the applied input, after limits and safety
# logic, not the requested one.

uint8 SOURCE_SIMULATOR=0
uint8 SOURCE_HARDWARE=1

uint8 VALVE_CLOSED=0    # chamber sealed from its pumps: the air is held
uint8 VALVE_OPEN=1      # chamber connected to its pumps
uint8 VALVE_UNKNOWN=255 # no report from the device

# stamp: time of the report (node clock). frame_id: unused (empty).
std_msgs/Header header

# Who reports: SOURCE_SIMULATOR or SOURCE_HARDWARE.
uint8 source

# Command applied per segment, dimensionless in [-1, 1] (same meaning as
# ActuatorCommand.u); 0 while the watchdog holds the outputs off.
float64[3] u_applied

# PWM duty of the pressurising (inflate) and depressurising (deflate) pump of
# each segment, dimensionless in [0, 1].
float64[3] inflate_duty
float64[3] deflate_duty

# Valve state per segment, one of the VALVE_* constants.
uint8[3] valve_state

# Chamber gauge pressure per segment, Pa (relative to ambient). NaN where
# pressure_known is false (the prototype has no pressure sensors).
float64[3] chamber_pressure
bool pressure_known

# Link to the actuators is up (simulator: always true; hardware: the
# device answered within its timeout).
bool link_ok

# Every pump is held off and the valves in their safe state because commands
# stopped arriving (the watchdog) or, on hardware, no session is open yet
# (docs/serial_protocol.md section 3).
bool watchdog_tripped

# Counters since start-up: watchdog trips, and frames rejected (corrupt,
# truncated, refused) on either side of the link.
uint32 watchdog_trips
uint32 rejected_frames
