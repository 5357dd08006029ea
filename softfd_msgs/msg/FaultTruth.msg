# The simulator's ground truth about faults, published by `fem_sim` on
# `sim/fault_truth` whenever the set of active faults changes (reliable,
# transient_local: a late subscriber gets the current set).

# stamp: sim time of the change. frame_id: unused (empty).
std_msgs/Header header

# Every fault active at header.stamp (empty: the trunk is healthy). onset is
# the sim time each one became active.
Fault[] active
