# The POD-reduced state x_r = U_r^T x of the paper (eqs. 2, 12), structure
# preserving: x_r = [x_rq; x_rv]. Published on `reduced_state` by `fem_sim`
# when it is given a POD basis file (state feedback, simulation only).

# stamp: sim time of the state. frame_id: the robot base frame (`softfd_base`).
std_msgs/Header header

# Reduced coordinates: the first r_q entries are position-mode amplitudes
# (U_rq^T (q - q_rest)), m; the remaining r_v entries velocity-mode amplitudes
# (U_rv^T v), m/s. The basis is orthonormal, so the units carry over.
float64[] x_r

# Number of position-mode entries r_q at the front of x_r.
uint32 r_q

# Identifier of the basis file these coordinates belong to (its content
# hash). A consumer refuses a basis_id it was not configured with.
string basis_id
