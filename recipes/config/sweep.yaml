# recipes/sweep.py: a grid of training runs as Ray tasks, each run evaluated, one table
# (docs/scale-out.md). recipe names the training config (d3qn, baseline, smoke, ...; recipe_dir: a folder
# of more, e.g. studies/config); train holds the overrides of that recipe given to every run.
# Every key's type and rule: vertinav/eval/config.py (SweepConfig); `python recipes/sweep.py --help` lists them.
defaults:
  - schema: sweep            # the typed schema, registered when recipes/sweep.py imports vertinav.eval.config
  - evaluate@evaluation      # the Table I protocol (recipes/config/evaluate.yaml): evaluation.trials=12 ...
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

hydra:
  run:
    dir: .                   # the sweep writes only in sweep_dir
  output_subdir: null
  job:
    chdir: false
  help:
    app_name: sweep
    template: ${vertinav_recipe_help:sweep}

recipe: d3qn                 # the training config (recipes/config, or recipe_dir): d3qn, baseline, smoke, fast, ...
recipe_dir: null             # a folder of more training configs (studies/config); recipe is looked up there first
train: []                    # overrides of the training recipe, each a quoted string:
                             # 'train=["env.image.size=[12,16]","network.geometry=patch4"]'
seeds: [0, 1, 2]
grid: null                   # {key: [values]}: one group per point, e.g. {optim.lr: [1e-4, 2.5e-4]};
                             # the key recipe picks the training config: {recipe: [d3qn, baseline]}
sweep_dir: null              # null: runs/sweep_<recipe>; each run in sweep_dir/<group>_s<seed>
table_name: sweep            # the table's files in sweep_dir: <table_name>.md, .json and trials.csv (<table_name>_trials.csv)

address: null                # null: a local Ray on this machine (or the cluster of RAY_ADDRESS); auto / HOST:PORT: join it
ray:                         # ray.init of a local Ray
  num_cpus: null             # the CPUs it may use (null: all)
  include_dashboard: false
  worker_niceness: null      # niceness of its worker processes (null: Ray's 15); 0 on a machine shared with other work

resources:                   # Ray resources of each task
  num_cpus: 1                # per training run
  num_gpus: 0                # per training run
  threads: 1                 # torch threads of each run (the recipe's threads key)
  eval_num_cpus: 1           # per (run, map) evaluation job

eval_generalisation: false   # also fly evaluation.generalisation's procedural maps
evaluation:
  trials: 12                 # per map (Table I: 35)
  record: {trials: 0}        # no MCAP recordings

compare:
  metric: travel_distance    # a trial column: travel_distance (TD), flight_time (T), net_progress, bars_crossed
  pair: null                 # [A, B]: the groups whose ratio of seed means is reported; null: the grid's first two
  bootstrap_samples: 10000
  bootstrap_seed: 0
