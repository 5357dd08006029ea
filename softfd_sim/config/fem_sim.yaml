# fem_sim parameters (SI units). ros2 run softfd_sim fem_sim --ros-args --params-file <this file>
fem_sim:
  ros__parameters:
    mesh: default            # default (1k nodes) | medium | fine | paper (9.3k nodes)
    element_order: 2         # 1: linear tetrahedra | 2: quadratic (converged; the full FEM ~1 step/s)
    reduced_model: packaged  # the hyper-reduced plant stepped: packaged (the converged trunk shipped with
                             # softfd_sim, softfd_sim.PROTOTYPE_REDUCED_MODEL: the demo's plant, with
                             # element_order 2), a reduced_model .npz (bench/reduced_plant.py), or "": the full FEM
    plant: prototype         # prototype (Yeoh silicone, ringed chambers, 60 mm) | legacy (the 7 mm plant)
    dt: 0.01                 # s, implicit Euler step
    real_time: false         # false: as fast as the machine allows (/clock drives everyone)
    real_time_factor: 1.0    # with real_time: sim seconds per wall second
    duration: 0.0            # s of sim time, then hold still; 0: run until stopped
    command_timeout: 0.25    # s without a valid actuator_cmd: pumps off, valves closed
    lockstep: false          # true: each command acts command_latency after its stamp, and a step waits for it
                             # (the scenario runner's setting: the plant's input is fixed by the stamps, not
                             # by the host's load); false: the newest command received acts (any controller)
    command_latency: 0.01    # s from a command's stamp to the first step it acts in (lockstep)
    lockstep_timeout: 1.0    # wall s a step waits for its command before stepping without it (counted; from the first command on)
    pace_topic: ''           # a FaultStatus topic (fd_monitor's fd_status): steps wait while the sim is max_lead ahead of it
    max_lead: 1.0            # s of sim time the simulation may run ahead of pace_topic's newest stamp
    mocap_noise_std: 1.0e-4  # m, Gaussian noise per marker coordinate (optical systems: 0.02-0.15 mm)
    mocap_dropout_rate: 0.01 # probability that a marker is hidden in a frame
    mocap_latency: 0.01      # s between capture and delivery (stamps stay capture times)
    seed: 0                  # of the mocap noise and dropouts
    basis_file: ""           # POD basis .npz: publish reduced_state (state feedback)
    frame_id: softfd_base
    mocap_frame_id: mocap
    fault_schedule: ""       # YAML file with a scenario-style "faults:" list, scheduled at start
    start_when_connected: false  # hold at t = 0 until actuator_cmd has a publisher and mocap/markers a subscriber
    threads: 1               # of the element loops; 0: every core (fastest alone, slower beside busy processes)
