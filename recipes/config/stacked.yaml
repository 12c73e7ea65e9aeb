# Ablation: frames stacked as input channels (the D3QN of Xie et al. 2017 / Kim et al. 2022).
defaults:
  - d3qn
  - _self_
name: d3qn_stacked
network:
  arch: stacked
  shift: none
