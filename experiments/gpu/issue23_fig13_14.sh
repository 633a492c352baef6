#!/usr/bin/env bash
# Issue 23, point 4 and its no-regression check, on the offline GPU machine from the repository
# root with ./wheels carried:  OUT=/some/folder bash experiments/gpu/issue23_fig13_14.sh
# Fig. 14 (BRICPPF, now with geometric registrations, against Batch RANSAC case d), Fig. 13 as the
# paper wrote Batch RANSAC (no ICP polish), then Fig. 13 with ours and Fig. A1, all in full
# float32. Each has its own limit (seconds; 0 skips it) and is packed into $OUT/NAME.tgz when it
# ends, so what finished comes back when the call runs out. On 2026-12-15 (H100, TensorFloat32)
# Fig. 13's cases took 0.02-0.05 s per run-step with 50 runs in one chunk.
source experiments/gpu/common.sh
[ "${T_14:-150}" != 0 ] && run_packed fig14 ${T_14:-150} experiment=fig14 scale=paper
[ "${T_13P:-300}" != 0 ] && run_packed fig13_paper ${T_13P:-300} experiment=fig13_paper scale=paper
[ "${T_13:-0}" != 0 ] && run_packed fig13 ${T_13} experiment=fig13 scale=paper
[ "${T_A1:-0}" != 0 ] && run_packed figA1 ${T_A1} experiment=figA1 scale=paper
true
