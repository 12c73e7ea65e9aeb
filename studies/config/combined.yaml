# The combined reading of the proposed reward (studies/journal.md, rounds 16-17), the recipe's reading
# (recipes/config/d3qn.yaml, chosen on the validation maps: docs/results/validation.md) at the camera's own size:
# - the turning zone from the drone's swept path (Eq. 8, the `swept_path` reading),
# - a bar face across the corridor seen from off the flight level read as the way back to it
#   (Eq. 9, the `face_toward_cruise` reading),
# - training episodes end at real contact only, as the baseline's do.
# Six seed pairs at 36 x 48, greedy, on the test maps: TD ratio to the baseline 1.49 / 2.02 / 2.19.
# python recipes/d3qn.py --config-dir studies/config --config-name combined
defaults:
  - d3qn
  - override learner: conv24  # the 24 x 32 learner its kept results were trained with
  - _self_
name: d3qn_combined
env:
  image: {size: null}      # the camera's own size, as the kept results were trained (the recipes resize to 24 x 32)
  sim:
    # the readings of d3qn.yaml, written out: the kept results' reading whatever the recipe's default becomes
    reward_readings:
      - clearance_gating
      - cruise_altitude
      - swept_path: {half_width: 0.5}
      - face_toward_cruise: {min_span_deg: 36}
    terminate_on_lidar: false
optim:
  updates_per_batch: 8    # update-to-data ratio 0.5, as its kept results were trained (the recipe's 0.25 came after)
