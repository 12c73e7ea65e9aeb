# Test map A (paper Fig. 4A): pillars and horizontal bars on a closed circuit.
name: map_a
description: rectangular circuit with pillars and low / high horizontal bars
height: 3.0
corridor:
  loop: [[0, 0], [36, 0], [36, 20], [0, 20]]
  width: 3.0
obstacles:
  - {type: pillar, s: 6.0, d: 0.7, radius: 0.25}
  - {type: bar, s: 12.0, z: 0.675, thickness: 1.35}
  - {type: pillar, s: 18.0, d: -0.7, radius: 0.3}
  - {type: bar, s: 25.0, z: 2.075, thickness: 1.85}
  - {type: pillar, s: 31.0, d: 0.6, radius: 0.25}
  - {type: pillar, s: 42.0, d: -0.6, radius: 0.25}
  - {type: bar, s: 47.0, z: 0.675, thickness: 1.35}
  - {type: pillar, s: 62.0, d: 0.0, radius: 0.3}
  - {type: bar, s: 70.0, z: 2.075, thickness: 1.85}
  - {type: pillar, s: 80.0, d: 0.7, radius: 0.25}
  - {type: pillar, s: 96.0, d: -0.7, radius: 0.25}
  - {type: bar, s: 102.0, z: 0.675, thickness: 1.35}
starts:
  - {s: 1.0, z: 1.2}
  - {s: 29.0, z: 1.2}
  - {s: 57.0, z: 1.2}
  - {s: 85.0, z: 1.2}
