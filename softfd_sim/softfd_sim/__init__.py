"""softfd_sim: FEM simulator of the three-segment pneumatic soft trunk.

The core modules (mesh, material, time integration, pneumatics, faults) are
plain numpy/scipy and import no rclpy; the ``fem_sim`` node wires them to
ROS topics, services and parameters.
"""
