# @package _global_
# A few minutes on a laptop CPU: 2 runs per object and variant, 3 steps (compilation dominates).
# Command-line overrides (experiment.n_runs=5) still win.
experiment:
  n_runs: 2
  n_steps: 3
  chunk: 2
db:
  parts:
    n_steps: 24           # part-database scan steps per object (edges20 experiments only)
