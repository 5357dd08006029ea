# The fault detector's per-sample status (paper Section V), published by
# `fd_monitor` on `fd_status` for every `end_effector` sample it processes.
# Output channel order, as in EndEffectorState:
#   [x, y, z, vx, vy, vz]: positions in m, velocities in m/s.

uint8 STATE_WARMUP=0      # observer converging: residuals computed, no decision made
uint8 STATE_MONITORING=1  # decisions made; no fault
uint8 STATE_FAULT=2       # a fault was detected and is latched until re-armed
uint8 STATE_STALE=3       # no valid measurement within the timeout: no decision
uint8 STATE_UNTRAINED=4   # the commands drive the robot where the model was not trained: no decision

# stamp: stamp of the end_effector sample. frame_id: the robot base frame.
std_msgs/Header header

# One of the STATE_* constants.
uint8 state

# FD observer output y_bar = C_r x_bar (eq. 19), m and m/s.
float64[6] y_bar

# The measurement y it is compared with, m and m/s.
float64[6] y

# FD signal per channel: the L1 norm (1/T) * integral_{t-T}^{t} |y_bar_i - y_i| dt
# over the sliding window T (window_length), m and m/s.
float64[6] residual

# Threshold rho_bar_i per channel, same units as residual.
float64[6] threshold

# residual[i] > threshold[i] in this sample.
bool[6] exceeded

# A fault is latched (state == STATE_FAULT).
bool fault

# Window length T of the L1 norm, s.
float64 window_length

# Identifier of the model in use (its content hash): with task patterns, the model of the pattern in force.
string model_id

# With task patterns (fd_monitor's patterns_folder): the task whose model judges, or "" when the commands are
# those of no trained task (state STATE_UNTRAINED); "" with one model.
string task
