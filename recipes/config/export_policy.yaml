# recipes/export_policy.py: every key, its type and rule in vertinav/eval/config.py; `python recipes/export_policy.py --help` lists them.
defaults:
  - schema: export_policy               # the typed schema, registered when recipes/export_policy.py imports vertinav.eval.config
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

hydra:
  run:
    dir: .                   # the recipe writes only dst
  output_subdir: null
  job:
    chdir: false
  help:
    app_name: export_policy
    template: ${vertinav_recipe_help:export_policy}
