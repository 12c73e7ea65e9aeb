# recipes/make_pictures.py: every key, its type and rule in vertinav/eval/config.py; `python recipes/make_pictures.py --help` lists them.
defaults:
  - schema: make_pictures               # the typed schema, registered when recipes/make_pictures.py imports vertinav.eval.config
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
    app_name: make_pictures
    template: ${vertinav_recipe_help:make_pictures}
