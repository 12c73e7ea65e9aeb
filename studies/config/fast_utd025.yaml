# The fast learner (recipes/config/fast.yaml) at the recipe's update-to-data ratio 0.25 (4 gradient steps of 32 per
# 16 frames): the candidate that became the default recipe (its composed config is d3qn.yaml's but for the name;
# docs/training.md, "The default learner"), kept under its name for its ten kept seeds.
# python recipes/d3qn.py --config-dir studies/config --config-name fast_utd025
defaults:
  - fast
  - _self_
name: d3qn_fast_utd025
optim:
  updates_per_batch: 4
