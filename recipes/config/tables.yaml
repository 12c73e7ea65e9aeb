# recipes/tables.py: every key, its type and rule in vertinav/eval/config.py; `python recipes/tables.py --help` lists them.
defaults:
  - schema: tables               # the typed schema, registered when recipes/tables.py imports vertinav.eval.config
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

hydra:
  run:
    dir: .                   # the recipe writes only where out says
  output_subdir: null
  job:
    chdir: false
  help:
    app_name: tables
    template: ${vertinav_recipe_help:tables}
