#!/usr/bin/env bash
# One device call for issues 20 and 23 (on the offline GPU machine, from the repository root, with
# ./wheels carried):  OUT=/some/folder bash experiments/gpu/issue20_23.sh
# 1. Fig. 17 at paper scale twice, in two processes: the second reads the first's compiled
#    programs from the persistent cache (issue 20: first call vs second call).
# 2. Fig. 15 at paper scale with certified free space, with Batch RANSAC's feature pruning by a
#    quota per object (issue 23, point 3; BRICPPF's default), then with the paper's top-W.
# Every step has its own time limit, so what finished comes back when a later step runs out.
source experiments/gpu/common.sh
run_figure fig17_pass1 ${T_FIG:-150} experiment=fig17 scale=paper experiment.chunk=60
run_figure fig17_pass2 ${T_FIG:-150} experiment=fig17 scale=paper experiment.chunk=60
run_figure fig15_ppo ${T_15:-150} experiment=fig15 scale=paper free_space=certified experiment.chunk=60
run_figure fig15_base ${T_15:-150} experiment=fig15 scale=paper free_space=certified \
  estimator.ransac.prune_per_object=false experiment.chunk=60
true
