# The committed Table I: the protocol of evaluate.yaml, written into docs/results/ (tracked in git).
# python recipes/evaluate.py --config-name table1
defaults:
  - evaluate
  - _self_
out_dir: docs/results
