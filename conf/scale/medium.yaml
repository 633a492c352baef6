# @package _global_
# A comparison with the paper on a CPU: 5 runs per object and variant, 10 steps (about 5-10 min
# per figure on 2 cores for BRICPPF; the part figures take longer, about 7 s per run-step).
# Paper parameters otherwise. Command-line overrides (experiment.n_runs=10) still win.
experiment:
  n_runs: 5
  n_steps: 10
  chunk: 5
db:
  parts:
    n_steps: 60           # part-database scan steps per object (edges20 experiments only)
