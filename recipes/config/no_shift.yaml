# Ablation: the same CNN without temporal shift.
defaults:
  - d3qn
  - _self_
name: d3qn_no_shift
network:
  shift: none
