# SafetyEnvelope at the simulator's training speeds (vx 0.8 / 0.4 m/s, omega 0.5 / 0.25 rad/s, vz 0.4 / 0.2 m/s):
# the SITL drone then flies what the policy was trained on. The paper's real-flight envelope
# (ros/vertinav_bebop.launch) flies 4 x slower forward. Never fly this on a real drone indoors.
max_vx: 0.8
max_wz: 0.5
max_vz: 0.4
forward_only: true
vx_levels: [0.8, 0.4]
wz_levels: [0.5, 0.25]
vz_levels: [0.4, 0.2]
max_twist_linear_x: 0.8
max_twist_linear_z: 0.4
max_twist_angular_z: 0.3
