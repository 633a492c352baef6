#!/usr/bin/env bash
# One device call for what issues 23 and 24 still need at paper scale (offline GPU machine,
# repository root, ./wheels carried):  OUT=/some/folder bash experiments/gpu/issue23_24_next.sh
# Each step has its own limit (seconds; 0 skips it), so what finished comes back when a later one
# runs out. Measured on an H200 on 2026-12-21: Fig. 15 certified (60 runs x 40 steps) 88 s with
# its compilation, Fig. 20 131 s with the part scan.
# 1. underwater6 (six pads underwater, Fig. 15 protocol), certified free space: issue 23 point 6.
# 2. Fig. 19 at paper scale with 20 runs per object, as issue 24 asks (the paper: 20 runs in all,
#    so conf/experiment/fig19.yaml has 5 for each of its 4 objects).
# 3. Fig. 18 with certified free space (its misses were all search failures with the default).
# 4. Fig. 14 (BRICPPF vs Batch RANSAC case d) and Fig. 13 without the ICP polish: issue 23 point 4.
source experiments/gpu/common.sh
[ "${T_UW6:-150}" != 0 ] && run_figure underwater6 ${T_UW6:-150} experiment=underwater6 scale=paper free_space=certified experiment.chunk=60
[ "${T_19:-200}" != 0 ] && { python3 -m tactile_jax.db build --objects edges20 --jobs 0 -q >> "$OUT/db.log" 2>&1
  run_figure fig19 ${T_19:-200} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20; }
[ "${T_18:-100}" != 0 ] && run_figure fig18_certified ${T_18:-100} experiment=fig18 scale=paper free_space=certified experiment.chunk=60
[ "${T_14:-0}" != 0 ] && run_figure fig14 ${T_14} experiment=fig14 scale=paper
[ "${T_13P:-0}" != 0 ] && run_figure fig13_paper ${T_13P} experiment=fig13_paper scale=paper
true
