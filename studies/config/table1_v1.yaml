# The untuned seed-level Table I (studies/table1_v1/protocol.md), kept as history: every seed's agent of the
# proposed reward (d3qn: the reading the validation table chose), of the baseline and of the paper's literal
# reading flies maps A, B, C and the generalisation maps, 12 trials each, beside the random policy.
#   python recipes/evaluate.py --config-dir studies/config --config-name table1_v1
# The seed tables go to studies/table1_v1/results/ (table1_seeds.{json,md,png}, table1_seeds_generalisation.*);
# the trials and the per-method tables to out_dir. The protocol keys are evaluate.yaml's, which
# tests/test_table1_seed_checkpoints.py pins.
defaults:
  - schema: evaluate                    # recipes/evaluate.py's typed schema (vertinav/eval/config.py)
  - hydra_settings/evaluate@_global_    # Hydra's settings of the recipe
  - _self_
role: test
seed: 1234
trials: 12
maps: [map_a, map_b, map_c]
flight_time_cap: 1000.0
start_noise: {xy: 0.3, z: 0.15, yaw_deg: 15.0}
epsilon: 0.0
depth_noise: null
disturbance: null
methods:
  random: null
  d3qn_s0: checkpoints/table1_seeds/d3qn_s0.pt
  d3qn_s1: checkpoints/table1_seeds/d3qn_s1.pt
  d3qn_s2: checkpoints/table1_seeds/d3qn_s2.pt
  d3qn_s3: checkpoints/table1_seeds/d3qn_s3.pt
  d3qn_s4: checkpoints/table1_seeds/d3qn_s4.pt
  d3qn_s5: checkpoints/table1_seeds/d3qn_s5.pt
  d3qn_s6: checkpoints/table1_seeds/d3qn_s6.pt
  d3qn_s7: checkpoints/table1_seeds/d3qn_s7.pt
  d3qn_s8: checkpoints/table1_seeds/d3qn_s8.pt
  d3qn_s9: checkpoints/table1_seeds/d3qn_s9.pt
  baseline_s0: checkpoints/table1_seeds/baseline_s0.pt
  baseline_s1: checkpoints/table1_seeds/baseline_s1.pt
  baseline_s2: checkpoints/table1_seeds/baseline_s2.pt
  baseline_s3: checkpoints/table1_seeds/baseline_s3.pt
  baseline_s4: checkpoints/table1_seeds/baseline_s4.pt
  baseline_s5: checkpoints/table1_seeds/baseline_s5.pt
  baseline_s6: checkpoints/table1_seeds/baseline_s6.pt
  baseline_s7: checkpoints/table1_seeds/baseline_s7.pt
  baseline_s8: checkpoints/table1_seeds/baseline_s8.pt
  baseline_s9: checkpoints/table1_seeds/baseline_s9.pt
  literal_s0: checkpoints/table1_seeds/literal_s0.pt
  literal_s1: checkpoints/table1_seeds/literal_s1.pt
  literal_s2: checkpoints/table1_seeds/literal_s2.pt
  literal_s3: checkpoints/table1_seeds/literal_s3.pt
  literal_s4: checkpoints/table1_seeds/literal_s4.pt
  literal_s5: checkpoints/table1_seeds/literal_s5.pt
  literal_s6: checkpoints/table1_seeds/literal_s6.pt
  literal_s7: checkpoints/table1_seeds/literal_s7.pt
  literal_s8: checkpoints/table1_seeds/literal_s8.pt
  literal_s9: checkpoints/table1_seeds/literal_s9.pt
generalisation:
  seeds: [95001, 95002, 95003]
  trials: 12
record:
  dir: runs/recordings
  trials: 0
seed_table:
  name: table1_seeds
  groups: {baseline: baseline, proposed: d3qn, literal: literal}
  out_dir: studies/table1_v1/results
out_dir: runs/eval/table1_v1_${now:%Y-%m-%d_%H-%M-%S}
threads: 2
jobs: 2
backend: local
