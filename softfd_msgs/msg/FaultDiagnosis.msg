# The isolation of one fault alarm: which fault mode, on which segment (issue #16; the decision rule:
# docs/fault_detection.md section 8). Published by `fd_monitor` on `fault_diagnosis` once per alarm when
# it runs with a model bank (reliable, transient_local, as fault_alarm: a late subscriber still gets it).

# stamp: publication time. frame_id: the robot base frame.
std_msgs/Header header

# The FaultAlarm this answers, and its detection time t_d.
uint32 alarm_id
builtin_interfaces/Time detection_time

# The stamp of the end_effector sample that decided (at most the isolation deadline after t_d).
builtin_interfaces/Time isolation_time

# False: unknown (no mode of the bank explained the data by the margin, or the healthy model did);
# then fault.type is TYPE_NONE.
bool isolated

# The isolated mode: type and segment (SEGMENT_ALL for the supply). magnitude and onset are not
# estimated (0).
Fault fault

# False when the type was isolated but not its segment (a tube or a stuck segment whose segments the
# bank could not tell apart by the deadline; fault.segment is then SEGMENT_ALL). Always true for the
# supply.
bool segment_isolated

# What told the segment: "bank" (the models' scores) or "chamber_pressure" (a stuck segment's segment from
# the chamber pressures in actuator_state, where the actuators report them: the chamber that no longer
# moves the tip; docs/fault_detection.md section 8).
string segment_evidence

# With "bank": the runner-up's score over the winner's at isolation_time (>= the margin when isolated).
# With "chamber_pressure": the second smallest pressure-to-tip gain over the held chamber's.
float64 ratio

# The bank's modes ("none", "tube_blocked_0", ..., "supply_overvoltage") and their scores at
# isolation_time: each model's largest L1 residual over the detection thresholds.
string[] modes
float64[] scores

# Human-readable summary, e.g. "isolated: tube_blocked on segment 0, 0.62 s after detection".
string message
