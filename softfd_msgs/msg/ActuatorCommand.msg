# The actuator input u of the paper's model (eq. 10): one signed, normalised
# pump command per segment. Published on `actuator_cmd` by the excitation node,
# an operator or a controller; consumed by `fem_sim` (simulation) or
# `arduino_bridge` (hardware), and by `fd_monitor`, which holds the last value
# between messages.

# stamp: time the command was issued (node clock; sim time under use_sim_time).
# frame_id: unused (empty).
std_msgs/Header header

# u[i] for segment i = 0, 1, 2, dimensionless, in [-1, 1]:
#   +1 full inflation (pressurising pump at full duty),
#   -1 full deflation (depressurising pump at full duty),
#    0 hold (both pumps off, chamber sealed).
# Receivers reject a message with a non-finite entry and clip |u[i]| to 1.
float64[3] u
