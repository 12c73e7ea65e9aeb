# The paper's baseline reward (baseline.yaml) with a 48 x 64 depth camera of the default field of view:
# the camera-matched partner of combined_cam64.yaml (docs/results.md, session 19).
defaults:
  - baseline
  - _self_
name: d3qn_baseline_cam64
env:
  env:
    camera: {height: 48, width: 64}
