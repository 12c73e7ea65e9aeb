# A complete short training run (CI): a few hundred frames, every part exercised.
defaults:
  - d3qn
  - _self_
name: smoke
env:
  num_envs: 2
network:
  channels: [8, 16, 16]
  hidden: 64
optim:
  updates_per_batch: 1
collector:
  total_frames: 320
  frames_per_batch: 16
  init_random_frames: 64
  annealing_frames: 200
buffer:
  size: 1000
logger:
  log_interval: 64
  eval_interval: 160
  eval_episodes: 1
  eval_max_steps: 40
checkpoint:
  interval: 160
