# The recurrent training input (paper Section IV-D: the NN input must be recurrent for
# deterministic learning): three sines, 8 s period, 120 deg apart, so the trunk tip
# circles and every chamber inflates and deflates once per period.
input:
  type: sine
  amplitude: [0.6, 0.6, 0.6]
  offset: [0.0, 0.0, 0.0]
  period: [8.0, 8.0, 8.0]
  phase: [0.0, 2.0944, 4.1888]
