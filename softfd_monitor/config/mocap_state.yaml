# mocap_state parameters (SI units). ros2 run softfd_monitor mocap_state --ros-args --params-file <this file>
mocap_state:
  ros__parameters:
    input: markers                   # markers (softfd_msgs/Markers) | pose (geometry_msgs/PoseStamped)
    markers_topic: mocap/markers
    pose_topic: mocap/pose
    input_reliability: reliable      # best_effort for drivers that publish with the sensor_data profile
    frame_id: softfd_base
    labels: [cap_0, cap_1, cap_2, cap_3, cap_4]
    # marker positions in the cap frame (origin: the end-effector point), m, x y z per label:
    # the simulator's cap (softfd_sim.trunk.DEFAULT_MARKERS). Remove to capture the template
    # at start-up with the robot at rest (its frame: base axes, origin at the markers' centroid).
    template: [0.024, 0.0, 0.012, 0.006, 0.023, 0.012, -0.019, 0.012, 0.012,
               -0.015, -0.019, 0.012, 0.011, -0.024, 0.012]
    ee_offset: [0.0, 0.0, 0.0]       # end-effector point in the template frame, m
    mocap_to_base_translation: [0.0, 0.0, 0.0]   # m: p_base = R p_mocap + t
    mocap_to_base_rotation: [0.0, 0.0, 0.0, 1.0]  # quaternion x y z w
    max_fit_residual: 0.002          # m, RMS; above it the worst marker is dropped and the fit redone
    min_markers: 3
    velocity_window: 0.05            # s; velocity delay about half of it. Monitor with the window the
                                     # training bags were recorded with: the model learned its lag
    max_gap: 0.1                     # s between frames before the velocity history restarts
    capture_frames: 50               # complete frames averaged when capturing the template
    stale_timeout: 0.2               # s without a valid pose: /diagnostics STALE
