# The fast learner at update-to-data ratio 0.5: about 4x fbf9df7's frames/s in the training benchmark
# (3.84x and 4.04x in two runs; whole runs 3.18x; docs/training.md, "The fast learner" and "Throughput").
# The recipe with 12 x 16 frames, 4 x 4 patch convolutions of 16 channels, a 64-unit head, the loss from the tensors
# and one Ray collector a batch ahead of the learner; seven seeds fly TD 1.13 (0.82-1.50) and net progress 1.20
# (0.86-1.61) times the recipe's ten at 0.5 on the validation maps, 6 of 7 over the ten-seed check's mark.
# Not the default.
# Needs Ray: pip install -e ".[ray]".
defaults:
  - d3qn
  - _self_
name: d3qn_fast
threads: 1                 # the learner keeps one core; the remote collector's drones step on the other
env:
  image: {size: [12, 16]}  # the 24 x 32 frames area-averaged once more
network:
  geometry: patch4         # 4 x 4 patches of stride 4, 3 x 3 of stride 1, 3 x 3 of stride 2: 12 x 16 -> 3 x 4 -> 2 x 2
  channels: [16, 16, 16]   # a 4 x 4 patch's 16 pixels into 16 channels
  hidden: 64
loss:
  impl: direct             # DirectDQNLoss: DQNLoss's loss to 1e-6 (vertinav/objectives/direct.py)
optim:
  updates_per_batch: 8     # update-to-data ratio 0.5
collector:
  backend: ray
  num_collectors: 1
  prefetch: true           # batch k+1 collected while the learner learns from batch k
