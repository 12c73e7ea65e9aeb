# Training maze (paper Fig. 3): a U-shaped closed circuit with every obstacle kind.
# Low bars stand on the floor (0-1.35 m) and must be climbed over (above 1.75 m
# with the paper's 0.4 m clearance); high bars hang from the ceiling (1.15-3.0 m)
# and must be ducked under (below 0.75 m). Each leaves exactly one passage, and at
# the 1.2 m start height both physically block the way. Ten start poses, six of them within
# 2.5 m in front of a bar (paper §V-A).
name: train
description: U-shaped training maze with pillars, columns, drums, panels, humans, low and high bars
height: 3.0
corridor:
  loop: [[0, 0], [30, 0], [30, 16], [18, 16], [18, 8], [10, 8], [10, 16], [0, 16]]
  width: 3.0
obstacles:
  - {type: pillar, s: 5.0, d: 0.8, radius: 0.25}
  - {type: bar, s: 9.5, z: 0.675, thickness: 1.35}
  - {type: human, s: 14.0, d: -0.7}
  - {type: bar, s: 19.0, z: 2.075, thickness: 1.85}
  - {type: cylinder, s: 24.5, d: 0.7, radius: 0.4, height: 1.0}
  - {type: column, s: 34.0, d: -0.6, size: 0.5}
  - {type: bar, s: 39.0, z: 0.675, thickness: 1.35}
  - {type: panel, s: 43.0, d: 0.8, length: 1.4, yaw: 90}
  - {type: human, s: 50.0, d: 0.6}
  - {type: bar, s: 54.0, z: 2.075, thickness: 1.85}
  - {type: pillar, s: 62.0, d: 0.0, radius: 0.3}
  - {type: bar, s: 70.0, z: 0.675, thickness: 1.35}
  - {type: human, s: 78.0, d: -0.6}
  - {type: bar, s: 86.5, z: 2.075, thickness: 1.85}
  - {type: pillar, s: 96.0, d: -0.7, radius: 0.25}
  - {type: bar, s: 100.0, z: 0.675, thickness: 1.35}
  - {type: panel, s: 104.5, d: -0.8, length: 1.4, yaw: 90}
starts:
  - {s: 1.0, z: 1.2}
  - {s: 7.5, z: 1.2}     # in front of a low bar
  - {s: 17.0, z: 1.2}    # in front of a high bar
  - {s: 28.0, z: 1.2}
  - {s: 37.0, z: 1.2}    # in front of a low bar
  - {s: 47.5, z: 1.2}
  - {s: 52.0, z: 1.2}    # in front of a high bar
  - {s: 67.5, z: 1.2}    # in front of a low bar
  - {s: 84.5, z: 1.2}    # in front of a high bar
  - {s: 93.5, z: 1.2}
