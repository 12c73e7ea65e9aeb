# The fast learner at update-to-data ratio 0.5: about 3x fbf9df7's frames/s, 2.59-3.37x in whole runs side by side
# (docs/training.md, "The fast learner" and "Throughput").
# The recipe with 12 x 16 frames, a 64-unit head, the loss from the tensors and one Ray collector a batch ahead
# of the learner; ten seeds fly TD 1.03 (0.83-1.28) and net progress 0.87 (0.59-1.22) times the recipe's ten
# at 0.5 on the validation maps, 7 of 10 seeds over the ten-seed check's mark. Not the default.
# Needs Ray: pip install -e ".[ray]".
defaults:
  - d3qn
  - _self_
name: d3qn_fast
threads: 1                 # the learner keeps one core; the remote collector's drones step on the other
env:
  image: {size: [12, 16]}  # the 24 x 32 frames area-averaged once more
network:
  hidden: 64
loss:
  impl: direct             # DirectDQNLoss: DQNLoss's loss to 1e-6 (vertinav/objectives/direct.py)
optim:
  updates_per_batch: 8     # update-to-data ratio 0.5
collector:
  backend: ray
  num_collectors: 1
  prefetch: true           # batch k+1 collected while the learner learns from batch k
