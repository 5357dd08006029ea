# The demo's reference task (softfd_monitor.demo.Plan.program; test_demo.py holds them equal): the tip circles
# twice (three sines 120 deg apart, 4 s) while the trunk extends and shortens once (a sine common to the
# chambers, 8 s), about a 0.2 offset. It is recurrent (paper Section IV-D: deterministic learning needs a
# recurrent NN input), and it is what the demo's model is trained on, so fem_sim and excitation started by
# hand with their defaults run a plant and a task that model knows.
input:
  type: sines
  offset: [0.2, 0.2, 0.2]
  terms:
    - {amplitude: [0.4, 0.4, 0.4], phase: [0.0, 2.0944, 4.1888], period: 4.0}
    - {amplitude: 0.4, period: 8.0}
