"""softfd_sim: FEM simulator of the three-segment pneumatic soft trunk.

The core modules (mesh, material, time integration, pneumatics, faults) are
plain numpy/scipy and import no rclpy; the ``fem_sim`` node wires them to
ROS topics, services and parameters.
"""

from pathlib import Path

#: The prototype plant's converged trunk (quadratic tetrahedra on the default mesh), hyper-reduced to 30 modes
#: and 136 of its 14040 cells (`softfd_sim.reduced_model`): the demo's plant. Made by bench/reduced_plant.py
#: (the command is in the file's metadata); its accuracy and speed: softfd_sim/README.md, BENCHMARKS.md.
PROTOTYPE_REDUCED_MODEL = Path(__file__).parent / 'data' / 'prototype_quadratic_r30.reduced.npz'
