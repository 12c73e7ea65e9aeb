# The fast learner (fast.yaml) trained on estimator-like depth: DepthNoise (vertinav/envs/transforms.py) at its
# defaults on every training frame, the noise model of the sim-to-real table's `sitl_noise` condition. For flights on
# a monocular depth model's output; what it keeps and what it costs under software in the loop: docs/deploy.md §8,
# "Randomisation that survives it". Not the default.
defaults:
  - fast
  - _self_
name: d3qn_fast_depth_noise
env:
  depth_noise: {scale_error: 0.15}  # DepthNoise's default; its other arguments keep theirs
