# The measured output y of the paper (eq. 10, p = 6): end-effector position
# and velocity, in the robot base frame. Published on `end_effector` by
# `mocap_state` (or as ground truth by `fem_sim` on `sim/end_effector_truth`).

uint8 STATUS_OK=0        # all markers seen, fit residual within bounds
uint8 STATUS_DEGRADED=1  # fitted on fewer markers (occlusion) or outliers rejected
uint8 STATUS_INVALID=2   # no trustworthy pose in this frame: do not use
uint8 STATUS_STALE=3     # no new mocap data within the timeout

# stamp: capture time of the mocap frame this state was computed from.
# frame_id: the robot base frame (default `softfd_base`), REP 103: z up.
std_msgs/Header header

# End-effector point position, m, and velocity, m/s, in header.frame_id.
# y = [position.x, position.y, position.z, velocity.x, velocity.y, velocity.z].
geometry_msgs/Point position
geometry_msgs/Vector3 velocity

# Orientation of the top cap in header.frame_id (unit quaternion).
geometry_msgs/Quaternion orientation

# Position (and orientation) are trustworthy in this sample.
bool valid
# Velocity is trustworthy (false until the estimator has enough history,
# and after a gap in the data until it has re-converged).
bool velocity_valid

# One of the STATUS_* constants.
uint8 status

# Number of markers the rigid fit used (0 to 255; the cap carries 5).
uint8 markers_used

# Root-mean-square distance between the fitted template and the markers
# used, m. NaN when no fit was made.
float64 fit_residual
