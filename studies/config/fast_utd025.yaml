# The fast learner (recipes/config/fast.yaml) at the recipe's update-to-data ratio 0.25 (4 gradient steps of 32 per
# 16 frames): a candidate for a default recipe that trains in minutes (docs/training.md, "The fast learner at 0.25").
# python recipes/d3qn.py --config-dir studies/config --config-name fast_utd025
defaults:
  - fast
  - _self_
name: d3qn_fast_utd025
optim:
  updates_per_batch: 4
