# The tuned Table I (docs/table1_protocol.md): every reward's ten final agents (checkpoints/table1_tuned/, each
# its reward's winning recipe at seeds 0-9) and the random policy fly maps A, B, C, the fresh test maps and the
# generalisation maps, 12 trials each, from the protocol's start poses; the table, with the tuning block of
# docs/results/tuning.json, goes to docs/results/table1_seeds.{json,md,png} and table1_seeds_trials.csv, the
# trials and per-method tables to out_dir.
#   python recipes/evaluate.py --config-name table1_seeds
# A config of its own, not evaluate.yaml's defaults: those would add evaluate.yaml's methods (a merge keeps
# keys); the protocol keys below are evaluate.yaml's, which tests/test_table1_tuned.py pins.
defaults:
  - schema: evaluate                    # recipes/evaluate.py's typed schema (vertinav/eval/config.py)
  - hydra_settings/evaluate@_global_    # Hydra's settings of the recipe
  - _self_
role: test
seed: 1234
trials: 12
maps: [map_a, map_b, map_c, "procedural:700001", "procedural:700002", "procedural:700003"]  # A, B, C; the fresh test maps
flight_time_cap: 1000.0
start_noise: {xy: 0.3, z: 0.15, yaw_deg: 15.0}
epsilon: 0.0
depth_noise: null
disturbance: null
methods:
  random: null
  proposed_s0: checkpoints/table1_tuned/proposed_s0.pt
  proposed_s1: checkpoints/table1_tuned/proposed_s1.pt
  proposed_s2: checkpoints/table1_tuned/proposed_s2.pt
  proposed_s3: checkpoints/table1_tuned/proposed_s3.pt
  proposed_s4: checkpoints/table1_tuned/proposed_s4.pt
  proposed_s5: checkpoints/table1_tuned/proposed_s5.pt
  proposed_s6: checkpoints/table1_tuned/proposed_s6.pt
  proposed_s7: checkpoints/table1_tuned/proposed_s7.pt
  proposed_s8: checkpoints/table1_tuned/proposed_s8.pt
  proposed_s9: checkpoints/table1_tuned/proposed_s9.pt
  baseline_s0: checkpoints/table1_tuned/baseline_s0.pt
  baseline_s1: checkpoints/table1_tuned/baseline_s1.pt
  baseline_s2: checkpoints/table1_tuned/baseline_s2.pt
  baseline_s3: checkpoints/table1_tuned/baseline_s3.pt
  baseline_s4: checkpoints/table1_tuned/baseline_s4.pt
  baseline_s5: checkpoints/table1_tuned/baseline_s5.pt
  baseline_s6: checkpoints/table1_tuned/baseline_s6.pt
  baseline_s7: checkpoints/table1_tuned/baseline_s7.pt
  baseline_s8: checkpoints/table1_tuned/baseline_s8.pt
  baseline_s9: checkpoints/table1_tuned/baseline_s9.pt
  literal_s0: checkpoints/table1_tuned/literal_s0.pt
  literal_s1: checkpoints/table1_tuned/literal_s1.pt
  literal_s2: checkpoints/table1_tuned/literal_s2.pt
  literal_s3: checkpoints/table1_tuned/literal_s3.pt
  literal_s4: checkpoints/table1_tuned/literal_s4.pt
  literal_s5: checkpoints/table1_tuned/literal_s5.pt
  literal_s6: checkpoints/table1_tuned/literal_s6.pt
  literal_s7: checkpoints/table1_tuned/literal_s7.pt
  literal_s8: checkpoints/table1_tuned/literal_s8.pt
  literal_s9: checkpoints/table1_tuned/literal_s9.pt
generalisation:
  seeds: [95001, 95002, 95003]
  trials: 12
record:
  dir: runs/recordings
  trials: 0
seed_table:
  name: table1_seeds
  groups: {baseline: baseline, proposed: proposed, literal: literal}
  out_dir: docs/results
  tuning: docs/results/tuning.json    # the "tuning" and "winner" blocks (recipes/tables.py mode=tuning)
out_dir: runs/eval/table1_seeds_${now:%Y-%m-%d_%H-%M-%S}
threads: 2
jobs: 2
backend: local
