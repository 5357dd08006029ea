# A fault alarm, published by `fd_monitor` on `fault_alarm` once per
# detection (reliable, transient_local: a subscriber that joins late still
# receives the last alarm). Channel order as in FaultStatus.

# stamp: publication time. frame_id: the robot base frame.
std_msgs/Header header

# Detection time t_d: the stamp of the first sample whose residual exceeded
# its threshold (paper Section V-B).
builtin_interfaces/Time detection_time

# Alarm count since start-up (1 for the first alarm); re-arming does not reset it.
uint32 alarm_id

# Indices (0 to 5) of the output channels whose residual exceeded the
# threshold at detection_time.
uint8[] channels

# Residuals and thresholds of all six channels at detection_time, m and m/s.
float64[6] residual
float64[6] threshold

# Identifier of the model in use (its content hash).
string model_id

# Human-readable summary, e.g. "fault detected on y1, y4 (residual/threshold 2.3, 1.4)".
string message
