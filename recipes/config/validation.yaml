# The validation protocol: where readings, hyper-parameters and snapshots are chosen, never on maps A, B, C.
# Procedural maps that neither training nor Table I uses (vertinav/eval/splits.py), the Table I rules
# (collision ends a trial, greedy, the policy sees depth only) with a 200 s cap and 12 trials a map.
#   python recipes/evaluate.py --config-name validation '+methods.s0=runs/d3qn_proposed/checkpoint.pt'
# Outputs under runs/eval/<date_time>/: table1.md (TD, T, net progress, bars crossed per map), trials.csv.
defaults:
  - evaluate
  - _self_
role: validation                # refuses a test map, the training maze and generalisation maps
maps: [procedural:80001, procedural:80002, procedural:80003]
trials: 12
flight_time_cap: 200.0
# methods: evaluate.yaml's random policy and committed agents (the conv24 learner's seed 0, the yardstick);
# add trained agents with +methods.NAME=checkpoint
generalisation: null
record:
  trials: 0
