#!/usr/bin/env bash
# One device call for issue 24, whole-object verification (offline GPU machine, repository root,
# ./wheels carried):   OUT=/some/folder bash experiments/gpu/issue24_verify.sh
# 1. Fig. 19 at paper scale, the paper's parts and the verification (its top five ranked in the
#    context of the recognised object, rank_in_context); T_19 seconds. Its first run scans the
#    edges20 part database (300 steps per object): the scan and the compile alone took 200 s on an
#    H100 on 2026-12-23, so give at least 320 s.
# 2. Optionally (T_20 > 0) Fig. 20 with the verification's free space (estimator.free_lam; off by
#    default: with the normals' vote alone field_inside failed in open cavities; with the winding
#    number of 2026-12-24 the medium CPU run no longer lost the martini glass, edges_parts.md),
#    T_20 seconds (the part scan is cached by step 1 when both run in one call).
export DB=edges20
source experiments/gpu/common.sh
VERIFY='{label: "parts + verification", estimator: {name: parts, verify: true}}'
FREE='{label: "parts + verification + free space", estimator: {name: parts, verify: true, free_lam: 0.02}}'
run_packed fig19 ${T_19:-360} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20 \
  "experiment.variants=[{label: parts, estimator: {name: parts}}, $VERIFY]"
[ "${T_20:-0}" != 0 ] && run_packed fig20 ${T_20} experiment=fig20 scale=paper "experiment.variants=[$FREE]"
true
