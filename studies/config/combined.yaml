# The combined reading of the proposed reward (studies/journal.md, rounds 16-17; off in d3qn.yaml):
# - the turning zone from the drone's swept path (Eq. 8, the `swept_path` reading),
# - a bar face across the corridor seen from off the flight level read as the way back to it
#   (Eq. 9, the `face_toward_cruise` reading),
# - training episodes end at real contact only, as the baseline's do.
# Six seed pairs, greedy: TD ratio to the baseline 1.49 / 2.02 / 2.19 (default readings 1.04 / 1.29 / 1.86).
# python recipes/d3qn.py --config-dir studies/config --config-name combined
defaults:
  - d3qn
  - _self_
name: d3qn_combined
env:
  image: {size: null}      # the camera's own size, as the kept results were trained (the recipes resize to 24 x 32)
  env:
    # d3qn.yaml's readings and two more (a list replaces d3qn.yaml's whole)
    reward_readings:
      - clearance_gating
      - cruise_altitude
      - swept_path: {half_width: 0.5}
      - face_toward_cruise: {min_span_deg: 36}
    terminate_on_lidar: false
