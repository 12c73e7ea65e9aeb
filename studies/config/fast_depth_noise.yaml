# The fast learner (recipes/config/fast.yaml, proposed reward) trained on estimator-like depth: DepthNoise
# (vertinav/envs/transforms.py) at its defaults on every training frame, the same noise model the sim-to-real
# table's `sitl_noise` condition flies (docs/deploy.md, "Randomisation that survives it").
# python recipes/d3qn.py --config-dir studies/config --config-name fast_depth_noise
defaults:
  - fast
  - _self_
name: d3qn_fast_depth_noise
env:
  depth_noise: {scale_error: 0.15}  # DepthNoise's default; its other arguments keep theirs
