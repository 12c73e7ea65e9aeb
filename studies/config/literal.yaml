# The proposed reward read literally (Eqs. 7-9 as the paper gives them, no named reading: docs/interpretations.md),
# training episodes ending on the Lidar collision thresholds of §III-B's collision rule, as the paper's do:
# reading 1 of the seed-level Table I's validation stage (studies/table1_v1/protocol.md), and its own row in the table.
# python recipes/d3qn.py --config-dir studies/config --config-name literal
defaults:
  - d3qn
  - override learner: conv24  # the 24 x 32 learner its kept results were trained with
  - _self_
name: d3qn_literal
env:
  sim:
    reward_readings: []    # a list replaces d3qn.yaml's whole
    terminate_on_lidar: true
optim:
  updates_per_batch: 8    # update-to-data ratio 0.5, as its kept results were trained (the recipe's 0.25 came after)
