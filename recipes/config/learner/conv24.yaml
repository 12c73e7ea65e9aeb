# @package _global_
# The 24 x 32 learner: three 5 x 5 / 3 x 3 / 3 x 3 convolutions of stride 2 over the 36 x 48 camera's depth
# area-averaged to 24 x 32, a 128-unit head, TorchRL's DQNLoss, the collector in the learner's process. It trained
# the tuned Table I's agents and the ablations' kept results (docs/results/); `learner=conv24` trains any recipe so.
threads: 2                 # torch intra-op threads for the learner (collection and learning take turns)
env:
  image: {size: [24, 32]}
network:
  geometry: stride2
  channels: [8, 16, 16]    # sized for CPU training (benchmarks/learner_micro.py)
  hidden: 128
loss:
  impl: torchrl            # TorchRL's DQNLoss
collector:
  prefetch: false
