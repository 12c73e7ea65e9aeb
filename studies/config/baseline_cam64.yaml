# The paper's baseline reward (baseline.yaml) with a 48 x 64 depth camera of the default field of view:
# the camera-matched partner of combined_cam64.yaml (studies/journal.md, round 19).
# python recipes/d3qn.py --config-dir studies/config --config-name baseline_cam64
defaults:
  - baseline
  - override learner: conv24  # the 24 x 32 learner its kept results were trained with
  - _self_
name: d3qn_baseline_cam64
env:
  image: {size: null}      # the camera's own size, as the kept results were trained (the recipes resize to 24 x 32)
  sim:
    camera: {height: 48, width: 64}
optim:
  updates_per_batch: 8    # update-to-data ratio 0.5, as its kept results were trained (the recipe's 0.25 came after)
