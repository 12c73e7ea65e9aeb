# The default learner (recipes/config/learner/fast.yaml) at update-to-data ratio 0.5 (8 gradient steps of 32 per 16
# frames), the ratio its first ten seeds were trained with: 7 of 10 over the ten-seed check's mark, one short of the
# check's 8 (docs/training.md, "The fast learner").
defaults:
  - d3qn
  - _self_
name: d3qn_fast
optim:
  updates_per_batch: 8     # update-to-data ratio 0.5
