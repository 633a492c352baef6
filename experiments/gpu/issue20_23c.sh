#!/usr/bin/env bash
# One device call for issues 20 and 23 (offline GPU machine, repository root, ./wheels carried):
#   OUT=/some/folder bash experiments/gpu/issue20_23c.sh
# 1. bench_compile at the paper estimator: first process vs second on one compilation cache
#    (issue 20: first call vs second call on a GPU); T_COMPILE seconds.
# 2. Fig. 16 with certified free space (issue 23), N16 runs per object; T_16 seconds.
source experiments/gpu/common.sh
t0=$(date +%s)
timeout ${T_COMPILE:-220} python3 experiments/bench_compile.py --setting paper --chunk 60 --steps 5 \
  --out "$OUT/compile.md" > "$OUT/compile.log" 2>&1
stamp "bench_compile paper (rc $?)" $t0
run_figure fig16_certified ${T_16:-220} experiment=fig16 scale=paper free_space=certified \
  experiment.n_runs=${N16:-20} experiment.chunk=${N16:-20}
true
