# arduino_bridge parameters (SI units). ros2 run softfd_arduino_bridge arduino_bridge --ros-args --params-file <this file>
arduino_bridge:
  ros__parameters:
    port: /dev/ttyACM0        # or any pyserial URL (e.g. rfc2217://host:port)
    baud: 115200
    command_rate: 50.0        # Hz of SET_COMMAND frames to the device
    command_timeout: 0.25     # s: a command older than this is replaced by zeros (pumps stop)
    device_timeout: 0.25      # s: the firmware watchdog (no valid command/heartbeat: all off)
    max_duty: 1.0             # |u| limit enforced by the firmware
    max_inflate_time: 5.0     # s of continuous inflation per segment before the firmware stops it
    telemetry_timeout: 0.5    # s without a valid frame from the device: reconnect
    handshake_timeout: 0.5    # s for the first HELLO's answer (doubling per HELLO, four at most) and CONFIG's
    backoff_initial: 0.2      # s, reconnect backoff, doubling ...
    backoff_max: 5.0          # ... up to this
    state_rate: 20.0          # Hz of actuator_state
