"""softfd_monitor: end-effector state from motion capture, and fault detection.

Section V of the paper: the FD observer (eq. 19) with the learned constant
model, L1-norm residuals over a sliding window, thresholds and latched
alarms. The core modules import no rclpy; nodes and CLIs call them.
"""
