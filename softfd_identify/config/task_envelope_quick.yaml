# A small envelope: the demo's quick plan (CI) trains on its orbits and monitors orbits drawn from it.
envelope:
  period: [4.0, 6.0]
  amplitude: [0.5, 1.0]
  circle_share: [0.4, 0.6]
  offset: [-0.1, 0.2]
  level: [-0.5, 1.0]
  hold: [3.0, 8.0]
  levels: 4
  weights: [1.0, 0.0, 0.0]   # orbits only
  duration: 600.0
