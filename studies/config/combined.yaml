# The combined reading of the proposed reward (studies/journal.md, rounds 16-17; off in d3qn.yaml):
# - the turning zone from the drone's swept path (Eq. 8, `turning_path_half_width`),
# - a bar face across the corridor seen from off the flight level read as the way back to it (Eq. 9),
# - training episodes end at real contact only, as the baseline's do.
# Six seed pairs, greedy: TD ratio to the baseline 1.49 / 2.02 / 2.19 (default reward 1.04 / 1.29 / 1.86).
# python recipes/d3qn.py --config-dir studies/config --config-name combined
defaults:
  - d3qn
  - _self_
name: d3qn_combined
env:
  env:
    reward_params:
      turning_path_half_width: 0.5
      off_level_face: toward_cruise
      face_min_span_deg: 36
    terminate_on_lidar: false
