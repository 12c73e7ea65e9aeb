# recipes/replay.py: a flight recording through a policy, offline. Every key, its type and rule in
# vertinav/eval/config.py (ReplayConfig); `python recipes/replay.py --help` lists them.
defaults:
  - schema: replay               # the typed schema, registered when recipes/replay.py imports vertinav.eval.config
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

# every key's default is the schema's: recording=FILE and checkpoint=FILE are required
hydra:
  run:
    dir: .                   # the recipe writes only where out says
  output_subdir: null
  job:
    chdir: false
  help:
    app_name: replay
    template: ${vertinav_recipe_help:replay}
