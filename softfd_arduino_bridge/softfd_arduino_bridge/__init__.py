"""softfd_arduino_bridge: the link from ``actuator_cmd`` to the pump and valve pins.

The serial protocol codec is plain Python with no rclpy import; the
``arduino_bridge`` node wires it to ROS topics and a serial port.
"""
