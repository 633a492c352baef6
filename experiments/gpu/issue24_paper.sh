#!/usr/bin/env bash
# One device call for issue 24 (offline GPU machine, repository root, ./wheels carried):
#   OUT=/some/folder bash experiments/gpu/issue24_paper.sh
# 1. Fig. 20 at paper scale (its first call scans the edges20 part database at the paper's 300
#    steps per object and computes the part fit matrix, both cached on the machine); T_20 seconds.
# 2. Fig. 19 at paper scale on the same part database; T_19 seconds (0 skips it).
# The part cache (324 MB on 2026-12-21) is too large to bring back; building it again costs about
# 30 s (Fig. 20 took 131 s with the scan, 100 s with it cached).
export DB=edges20
source experiments/gpu/common.sh
run_figure fig20 ${T_20:-360} experiment=fig20 scale=paper
[ "${T_19:-0}" != 0 ] && run_figure fig19 ${T_19} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20
true
