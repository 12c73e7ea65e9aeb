# The combined reading (combined.yaml) with a 48 x 64 depth camera of the default field of view
# (studies/journal.md, rounds 18-19): 1.46x the training time of 36 x 48.
# python recipes/d3qn.py --config-dir studies/config --config-name combined_cam64
# Against baseline_cam64.yaml, seeds 0, 2, 3, greedy: TD ratio 1.68 / 2.12 / 3.88.
defaults:
  - combined
  - _self_
name: d3qn_combined_cam64
env:
  sim:
    camera: {height: 48, width: 64}
