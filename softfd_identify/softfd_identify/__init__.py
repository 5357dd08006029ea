"""softfd_identify: POD model reduction and adaptive RBF NN identification.

Sections II and IV of the paper: snapshots -> POD basis (eqs. 4-6), Gaussian
RBF lattice (eq. 7), state- and output-feedback identifiers (eqs. 15, 17, 18)
and constant models from time-averaged weights (eq. 16), trained offline from
rosbag2 bags. The core modules import no rclpy; nodes and CLIs call them.
"""
