# @package _global_
# Hydra's settings of recipes/evaluate.py, included by every evaluation config (evaluate.yaml, table1_seeds.yaml):
# no output folder or log of Hydra's own, the working directory kept, the typed --help. A file apart, global:
# evaluate.yaml is also composed under a key of another config (sweep.yaml's evaluation).
defaults:
  - override /hydra/job_logging: none
  - override /hydra/hydra_logging: none

hydra:
  run:
    dir: .                   # the recipe writes only where out_dir, record.dir and seed_table.out_dir say
  output_subdir: null
  job:
    chdir: false
  help:
    app_name: evaluate
    template: ${vertinav_recipe_help:evaluate}
