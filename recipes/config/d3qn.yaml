# D3QN with temporal shift and the proposed Lidar-zone reward (paper §III-B, §IV).
# Values the paper does not give follow its lineage (Xie et al. 2017, Kim et al. 2022)
# or were measured here; each is marked and explained in docs/training.md.
# Every key is typed and range-checked (vertinav/training/config.py); `--help` documents them.
defaults:
  - optional schema: d3qn  # the typed schema, registered when recipes/d3qn.py imports vertinav.training.config
  - learner: fast          # the network's input, size and loss, and where the drones step (recipes/config/learner/):
                           # fast (default) | conv24, the 24 x 32 learner of the tuned Table I (learner=conv24)
  - override hydra/job_logging: none  # the recipe prints; no empty d3qn.log
  - _self_

name: d3qn_proposed
seed: 0
device: cpu                # cpu | cuda | cuda:N: the learner and the policy's inference; the env stays on the CPU

env:                       # vertinav.envs.make_env pipeline
  frames: 6                # §IV-A: six depth frames
  image: {mode: scale, min_depth: 0.1, max_depth: 6.0}  # size: the learner's
  depth_noise: null
  num_envs: 4              # drones flown side by side in one env: batched stepping and inference
  num_workers: 1           # > 1: ParallelEnv processes, each with num_envs drones
  parallel: true
  sim:                     # the simulator (vertinav.envs.config.DEFAULT_ENV_CONFIG)
    map: train
    reward: proposed
    reward_params: {}      # the paper's parameters (vertinav/envs/rewards/paper.py)
    # named readings that fill the paper's gaps (docs/interpretations.md); []: the paper literally.
    # The `combined` reading, chosen on the validation maps among the three built (docs/results/validation.md)
    reward_readings:
      - clearance_gating
      - cruise_altitude
      - swept_path: {half_width: 0.5}
      - face_toward_cruise: {min_span_deg: 36}
    terminate_on_lidar: false  # training episodes end at real contact, as the baseline's (docs/interpretations.md)
    max_steps: 500         # §V-A

network:
  arch: tsm                # tsm | stacked (Xie et al. 2017 ablation)
  shift: forward           # forward (paper, s = 5) | bidirectional (TSM) | none (ablation)
  # geometry, channels, hidden: the learner's
  norm: none               # none (paper) | layer: LayerNorm before every ReLU (PQN)

loss:
  gamma: 0.99              # lineage
  tau: 0.005               # Eq. 6, given in the paper
  target_update: soft      # soft (paper) | hard (ablation)
  hard_update_period: 1000
  loss_function: smooth_l1 # Huber
  n_steps: 3               # n-step returns (1 = the paper's one-step target, Eq. 5)
  # impl (torchrl: DQNLoss | direct: the same loss from the tensors): the learner's

optim:
  lr: 2.5e-4
  max_grad_norm: 10.0
  batch_size: 32           # lineage: 16-32
  updates_per_batch: 4     # gradient steps per 16-frame batch: update-to-data ratio 0.25 (DQN's one step per
                           # 4 frames); chosen on the validation maps over ten seeds (docs/training.md)
  reset_interval: 0        # gradient steps between shrink-and-perturb resets (BBF); 0: none
  reset_shrink: 0.5        # theta <- 0.5 theta + 0.5 fresh init at each reset

augment:
  random_shift: 0          # DrQ: shift each sampled depth stack by up to N pixels; 0: none

collector:
  total_frames: 150000
  frames_per_batch: 16
  init_random_frames: 2000
  eps_init: 1.0
  eps_end: 0.05
  annealing_frames: 80000

buffer:
  size: 50000              # lineage; uint8 6-frame stacks: ~1 GB (docs/training.md)

logger:
  backend: csv             # csv | tensorboard
  log_interval: 2000       # frames
  eval_interval: 20000     # frames; 0 disables the periodic greedy evaluation
  eval_map: procedural:80001   # a validation map (vertinav/eval/splits.py): never a test map
  eval_episodes: 2
  eval_max_steps: 500

checkpoint:
  interval: 10000          # frames
  interval_minutes: 5.0    # also every 5 minutes of wall time (inf: only by frames)
  snapshots: true          # also keep slim weights of every interval in run_dir/snapshots (1.5 MB each)
  save_buffer: false       # also dump the replay buffer (large) for an exact resume
  resume: true             # continue from run_dir/checkpoint.pt when it exists
  overwrite: false         # with resume=false on a run that has a checkpoint: delete it, its snapshots and logs
  init_from: null          # start from another run's weights (fine-tuning)

run_dir: runs/${name}

hydra:
  run:
    dir: .                 # the recipe makes run_dir itself, once the config is accepted
  output_subdir: null      # the recipe writes run_dir/hydra/{config,overrides}.yaml after its checks
  job:
    chdir: false
  help:
    app_name: d3qn
    template: ${vertinav_train_help:${hydra.runtime.config_sources}}
