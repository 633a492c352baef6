#!/usr/bin/env bash
# One device call for issues 20 and 23 after the pad-first planner's change (on the offline GPU
# machine, from the repository root, with ./wheels carried):  OUT=/some/folder bash experiments/gpu/issue20_23b.sh
# 1. Fig. 17 at paper scale twice, in two processes: the second reads the first's compiled
#    programs from the persistent cache (issue 20: first call vs second call).
# 2. Figs. 18, 16 (paper free space) and 15 (certified free space) at paper scale (issue 23).
# Every step has its own time limit (T_17, T_17B, T_18, T_16, T_15 seconds), so what finished
# comes back when a later step runs out.
source experiments/gpu/common.sh
run_figure fig17_pass1 ${T_17:-110} experiment=fig17 scale=paper experiment.chunk=60
run_figure fig17_pass2 ${T_17B:-80} experiment=fig17 scale=paper experiment.chunk=60
run_figure fig18 ${T_18:-90} experiment=fig18 scale=paper experiment.chunk=60
run_figure fig16 ${T_16:-90} experiment=fig16 scale=paper experiment.chunk=60
run_figure fig15_certified ${T_15:-110} experiment=fig15 scale=paper free_space=certified experiment.chunk=60
true
