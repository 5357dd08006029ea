# The repertoire of motions a model is trained for and a monitor judges (softfd_identify.tasks).
# Commands in units of u (|u| <= 1, + inflate, - deflate); times in s.
envelope:
  period: [4.0, 16.0]        # orbit period (the tip circles twice, the trunk extends once per period)
  amplitude: [0.3, 1.0]      # bound on |u - offset| (nearly reached), a fraction of the actuator range
  circle_share: [0.3, 0.7]   # of the amplitude in the circling term (the rest extends the trunk)
  offset: [-0.2, 0.3]        # every chamber's mean command in an orbit
  level: [-0.5, 1.0]         # a held or stepped command, per segment
  hold: [3.0, 8.0]           # how long each step of a step sequence is held
  levels: 4                  # steps in a drawn sequence (it repeats)
  weights: [0.6, 0.15, 0.25] # how often draw() picks an orbit, a hold, a step sequence
  duration: 600.0            # s a drawn step sequence is written out for
