# Ablation: hard target update every 1000 gradient steps instead of Eq. 6's soft update.
defaults:
  - d3qn
  - _self_
name: d3qn_hard_update
loss:
  target_update: hard
