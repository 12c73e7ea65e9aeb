# The proposed reward with the two readings `clearance_gating` and `cruise_altitude` and training episodes ending on
# the Lidar collision thresholds: reading 2 of the seed-level Table I's validation stage (studies/table1_v1/protocol.md,
# docs/results/validation.md), and the reading under which docs/training.md's ablations (input size, geometry,
# random shift, LayerNorm) were trained: their commands take `--config-dir studies/config --config-name clearance_cruise`.
# python recipes/d3qn.py --config-dir studies/config --config-name clearance_cruise
defaults:
  - d3qn
  - override learner: conv24  # the 24 x 32 learner its kept results were trained with
  - _self_
name: d3qn_clearance_cruise
env:
  sim:
    reward_readings: [clearance_gating, cruise_altitude]    # a list replaces d3qn.yaml's whole
    terminate_on_lidar: true
optim:
  updates_per_batch: 8    # update-to-data ratio 0.5, as its kept results were trained (the recipe's 0.25 came after)
