# The paper's baseline (§IV-D, Eq. 10): same agent, reward without Lidar.
defaults:
  - d3qn
  - _self_
name: d3qn_baseline
env:
  sim:
    reward: baseline
    reward_readings: []           # none: Eq. 10 has no Lidar zones to read
    terminate_on_lidar: false   # the baseline uses no Lidar: episodes end on real contact
