# @package _global_
# The default learner: 12 x 16 frames, 4 x 4 patch convolutions of 16 channels, a 64-unit head, the loss from the
# tensors, and one collector process a batch ahead of the learner (collection beside learning, a fixed weight lag
# of one batch). Chosen on the validation maps over ten seeds against the conv24 learner and the fast learner at
# update-to-data ratio 0.5 (docs/training.md, "The default learner").
threads: 1                 # the learner keeps one core; the collector process's drones step on the other
env:
  image: {size: [12, 16]}  # the 36 x 48 camera's depth area-averaged to 12 x 16
network:
  geometry: patch4         # 4 x 4 patches of stride 4, 3 x 3 of stride 1, 3 x 3 of stride 2: 12 x 16 -> 3 x 4 -> 2 x 2
  channels: [16, 16, 16]   # a 4 x 4 patch's 16 pixels into 16 channels
  hidden: 64
loss:
  impl: direct             # DirectDQNLoss: DQNLoss's loss to 1e-6 (vertinav/objectives/direct.py)
collector:
  prefetch: true           # batch k+1 collected in a process of its own while the learner learns from batch k
                           # (vertinav/training/local_prefetch.py; the weight lag: docs/training.md)
