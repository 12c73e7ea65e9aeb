# recipes/plots.py: every key, its type and rule in vertinav/eval/config.py; `python recipes/plots.py --help` lists them.
defaults:
  - schema: plots               # the typed schema, registered when recipes/plots.py imports vertinav.eval.config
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
    app_name: plots
    template: ${vertinav_recipe_help:plots}
