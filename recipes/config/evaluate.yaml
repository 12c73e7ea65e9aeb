# Table I protocol (paper §V-B): random, baseline-trained and proposed-trained agents
# on test maps A, B, C; 35 trials each; same actions, speeds and collision rule for all.
# recipes/evaluate.py: every key, its type and rule in vertinav/eval/config.py (EvalConfig);
# `python recipes/evaluate.py --help` lists them.
defaults:
  - schema@_here_: evaluate             # the typed schema, registered when vertinav.eval.config is imported
  - hydra_settings/evaluate@_global_    # Hydra's settings of the recipe
  - _self_
quick: false                    # true: 2 trials (and generalisation trials), 60 s cap, no recordings, where not set
role: test                      # test: Table I's maps; validation: refuses any test map (recipes/config/validation.yaml)
seed: 1234                      # start poses and perturbations: the same trials for every method
trials: 35
maps: [map_a, map_b, map_c]
flight_time_cap: 1000.0         # s of simulated flight (the paper's best average T is 992 s)
start_noise: {xy: 0.3, z: 0.15, yaw_deg: 15.0}   # trial-to-trial perturbation of the start poses
methods:
  random: null
  baseline: checkpoints/d3qn_baseline.pt
  proposed: checkpoints/d3qn_proposed.pt
generalisation:                 # procedurally generated maps never used in training
  seeds: [90001, 90002, 90003]
  trials: 12
out_dir: runs/eval/${now:%Y-%m-%d_%H-%M-%S}   # git-ignored; --config-name table1 rewrites the committed table
record:                         # MCAP recordings of a few trials (runs/ is git-ignored)
  dir: runs/recordings
  trials: 1                     # the first N trials of each agent on each map; 0: none
epsilon: 0.0                    # agents act epsilon-greedy (0: greedy). DQN's own protocol (Mnih 2015) used 0.05
depth_noise: null               # DepthNoise arguments: fly on monocular-estimator-like depth (sim-to-real check)
disturbance: null               # in-flight air disturbance, e.g. {force_std: 0.05, time_constant: 1.0} (N, s); null: deterministic
threads: 2                      # torch threads when jobs = 1
jobs: 2                         # (map, method) jobs flown in parallel processes
seed_table: null                # {name: table1_seeds, groups: {baseline: baseline, proposed: proposed[, ROW: GROUP]},
                                # out_dir: DIR}: Table I over seeds from methods named <group>_s<seed>
                                # (vertinav/eval/seed_table.py); out_dir: where its files go (null: out_dir)
backend: local                  # local: jobs in processes of this machine; ray: each job a Ray task (pip install -e '.[ray]')
