#!/usr/bin/env bash
# Issue 24: BRICPPF's geometric registrations inside recognition by parts (each region's BRICPPF
# against the part database; parts keep the paper's registration, G = 0, by default). On the
# offline GPU machine from the repository root with ./wheels carried:
#   OUT=/some/folder bash experiments/gpu/issue24_geometric.sh
# 1. Fig. 20 at paper scale with G = 200 of R = 200 (the first run scans the edges20 part
#    database, about 30 s, and caches it on the machine); T_20 seconds.
# 2. Fig. 19 at paper scale, 20 runs per object, with G = 200; T_19 seconds (0 skips it).
# 3. Fig. 20 with G = 200 and part fitting's count corrections (β = γ = 1) and finish_part; T_20C.
# Each is packed into $OUT/NAME.tgz when it ends. Baseline (G = 0): paper/fig20_h100_f32,
# fig19_h100_f32 (same card, full float32, 2026-12-22).
export DB=edges20
source experiments/gpu/common.sh
G=estimator.bricppf.ransac.geometric_registrations=${G:-200}
[ "${T_20:-200}" != 0 ] && run_packed fig20_g200 ${T_20:-200} experiment=fig20 scale=paper experiment.chunk=20 $G
[ "${T_19:-150}" != 0 ] && run_packed fig19_g200 ${T_19:-150} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20 $G
[ "${T_20C:-0}" != 0 ] && run_packed fig20_g200_corrected ${T_20C} experiment=fig20 scale=paper experiment.chunk=20 $G \
  estimator.fitting.balance=1.0 estimator.fitting.distinct_weight=1.0 exploration.finish_part=true
true
