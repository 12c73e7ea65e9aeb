# Test map C (paper Fig. 4C): more horizontal bars and more humans than B.
name: map_c
description: map B with more bars and more people
height: 3.0
corridor:
  loop: [[0, 0], [36, 0], [36, 20], [0, 20]]
  width: 3.0
obstacles:
  - {type: pillar, s: 6.0, d: 0.7, radius: 0.25}
  - {type: bar, s: 10.0, z: 0.675, thickness: 1.35}
  - {type: human, s: 14.0, d: -0.6}
  - {type: bar, s: 18.0, z: 2.075, thickness: 1.85}
  - {type: human, s: 22.0, d: 0.6}
  - {type: bar, s: 27.0, z: 0.675, thickness: 1.35}
  - {type: pillar, s: 31.0, d: 0.6, radius: 0.25}
  - {type: human, s: 41.0, d: -0.6}
  - {type: bar, s: 45.0, z: 2.075, thickness: 1.85}
  - {type: bar, s: 50.0, z: 0.675, thickness: 1.35}
  - {type: human, s: 53.5, d: 0.7}
  - {type: pillar, s: 62.0, d: 0.0, radius: 0.3}
  - {type: bar, s: 67.0, z: 2.075, thickness: 1.85}
  - {type: human, s: 71.0, d: -0.6}
  - {type: bar, s: 76.0, z: 0.675, thickness: 1.35}
  - {type: pillar, s: 80.0, d: 0.7, radius: 0.25}
  - {type: human, s: 87.0, d: -0.7}
  - {type: bar, s: 92.0, z: 2.075, thickness: 1.85}
  - {type: pillar, s: 96.0, d: -0.7, radius: 0.25}
  - {type: bar, s: 102.0, z: 0.675, thickness: 1.35}
  - {type: human, s: 107.0, d: 0.6}
starts:
  - {s: 1.0, z: 1.2}
  - {s: 29.0, z: 1.2}
  - {s: 57.0, z: 1.2}
  - {s: 85.0, z: 1.2}
