# fd_monitor parameters (SI units). ros2 run softfd_monitor fd_monitor --ros-args --params-file <this file>
# Thresholds are per output channel [x, y, z (m), vx, vy, vz (m/s)]; calibrate_thresholds writes them
# from healthy runs (a second --params-file after this one overrides these).
fd_monitor:
  ros__parameters:
    model_file: ""              # model .npz written by train (this, or patterns_folder)
    patterns_folder: ""         # task patterns: a folder of one model per task (train --task), recalled by the
                                # commands; thresholds then 6 per pattern in their names' order, and
                                # task_patterns (calibrate_thresholds writes it) names them
    thresholds: [.inf, .inf, .inf, .inf, .inf, .inf]   # rho_bar_i; inf: channel not used
    window_length: 1.5          # s, T of the L1 norm (paper: 1.5 s)
    observer_gain: 8.0          # K_y = -gain C_r^-1, 1/s (paper: 2; docs/fault_detection.md section 6)
    warmup: 10.0                # s after start without decisions (observer, window, robot start-up)
    resume_warmup: 3.0          # s after a gap longer than max_bridge, or a re-arm
    stale_timeout: 0.2          # s without a valid end_effector sample: STALE (no decision)
    max_bridge: 0.5             # s: a shorter gap is bridged by the model (no restart), a longer one restarts
    command_wait: 0.1           # s of newer samples a sample waits at most for the commands up to its stamp
    min_coverage: 0.5           # the model's coverage at the commanded state needed to judge (else UNTRAINED)
    max_command_distance: 0.05  # the command history (lags in u, air / stall pressure) at most this far from the training's (else UNTRAINED)
    pattern_settle: 10.0        # s after a change of task pattern before it judges (the chambers' air drains)
    plant: ""                   # the plant monitored, as the model file's metadata names plants ('': the plant a
                                # simulator announces, fem_sim's plant_identity on /diagnostics; none: not checked)
    thresholds_note: ""         # the thresholds' rule and data (calibrate_thresholds writes it)
    thresholds_block_length: .nan    # s, the blocks of the thresholds' extreme-value fit (calibrate_thresholds)
    thresholds_predicted_rate: .nan  # false alarms per hour the thresholds predict (.nan: not estimated)
    frame_id: softfd_base       # end_effector samples in another frame are refused
    # fault isolation (issue #16; docs/fault_detection.md section 8): off without a bank
    bank_folder: ""             # model bank folder (train_bank; its healthy model must be model_file)
    isolation_window: 1.0       # s, each bank model's L1 residual window
    isolation_margin: 1.5       # the leading mode's score x margin must stay below the runner-up's
    isolation_accept: 3.0       # the leading mode's score (largest residual / threshold) at most this
    isolation_hold: 0.5         # s the same mode must lead before it is the answer
    isolation_deadline: 3.0     # s after detection: unknown if no mode has held
    # where actuator_state reports chamber pressures (not on the prototype): a stuck segment's segment from
    # the chamber that no longer moves the tip (held_segment.py), answered at the deadline
    isolation_pressure_margin: 1.2   # the second smallest pressure-to-tip gain over the smallest
    isolation_pressure_swing: 2000.0 # Pa every chamber's pressure must swing by over the window
