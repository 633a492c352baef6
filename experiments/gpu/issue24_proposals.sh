#!/usr/bin/env bash
# One device call for issue 24, whole-object proposals (offline GPU machine, repository root,
# .gpu/site.tar.xz or ./wheels carried):   OUT=/some/folder bash experiments/gpu/issue24_proposals.sh
# 1. Fig. 20 at paper scale, the verification with the presses' free space (free_lam 0.02) and
#    whole-object Batch RANSAC proposing each step the best pose of the 8 best objects
#    (estimator.object_proposals), T_20 seconds; with DIS=1 the jumps go where the two best
#    verified objects disagree most (estimator.disagreement_jump). Its first run scans the edges20 part database
#    (300 steps per object, about 150 s of an H200's call on 2026-12-24).
# 2. Fig. 19 at paper scale with the same variant, T_19 seconds (the runs' keys do not depend on
#    the variant: the same runs as issue24_verify.sh's), its top five ranked in the context of
#    every verified object (rank_in_context).
export DB=edges20
source experiments/gpu/common.sh
if [ "${DIS:-0}" = 1 ]; then
  PROP='{label: "parts + verification + free space + object proposals + disagreement jumps", estimator: {name: parts, verify: true, free_lam: 0.02, object_proposals: 8, disagreement_jump: true}}'
else
  PROP='{label: "parts + verification + free space + object proposals", estimator: {name: parts, verify: true, free_lam: 0.02, object_proposals: 8}}'
fi
# the martini glass first: a call cut short keeps the finished chunks (the runs' keys follow the
# object's database index, not its place in the list: the same runs in any order)
run_packed fig20 ${T_20:-330} experiment=fig20 scale=paper "experiment.objects=[martini_glass,pitcher,teapot]" \
  "experiment.variants=[$PROP]"
[ "${T_19:-0}" != 0 ] && run_packed fig19 ${T_19} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20 \
  "experiment.variants=[$PROP]"
true
