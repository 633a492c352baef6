#!/usr/bin/env bash
# Issue 25: where a run-step goes on the GPU, with the defaults and with the feature pruning's
# alternatives, then the whole-run benchmark; on the offline GPU machine from the repository
# root with .gpu carried (bash experiments/gpu/wheels.sh first):  OUT=/some/folder bash experiments/gpu/issue25_profile.sh
# First stage 3's selection alone by top_k, top_k over object-aligned blocks of real rows
# (ransac.blocked_selection), packed-key sort and approx_min_k (T_SELECT); T_BLOCKED profiles
# the whole step with blocked_selection on, T_ICP with ICP on ICP_CONTACTS (128) of the 512
# evaluation contacts (icp_contacts), T_BOTH with both (their stages are separate rows); then each bench_profile.py call compiles seven programs (about 3 minutes on an H100); T_* limits
# them (0 skips one). RUNS / STEPS size bench_estimator.py (10,000 runs x 5 steps at about 400
# run-steps/s with today's defaults take 2-3 minutes after a compile of about one).
source experiments/gpu/common.sh
cd experiments
prof() {  # name, limit, bench_profile.py options
  local name=$1 limit=$2; shift 2; local t0=$(date +%s)
  timeout "$limit" python3 bench_profile.py --batch 64 --repeats 5 --out "$OUT/bench.md" "$@" > "$OUT/$name.log" 2>&1
  stamp "$name (rc $?)" $t0
}
[ "${T_SELECT:-90}" != 0 ] && prof selection ${T_SELECT:-90} --selection-only
[ "${T_DEFAULT:-200}" != 0 ] && prof profile_default ${T_DEFAULT:-200}
[ "${T_BLOCKED:-0}" != 0 ] && prof profile_blocked ${T_BLOCKED} --param ransac.blocked_selection=true
[ "${T_GLOBAL:-200}" != 0 ] && prof profile_global_top_w ${T_GLOBAL:-200} --param ransac.prune_per_object=false
[ "${T_ICP:-0}" != 0 ] && prof profile_icp${ICP_CONTACTS:-128} ${T_ICP} --param icp_contacts=${ICP_CONTACTS:-128}
[ "${T_BOTH:-0}" != 0 ] && prof profile_blocked_icp${ICP_CONTACTS:-128} ${T_BOTH} --param ransac.blocked_selection=true --param icp_contacts=${ICP_CONTACTS:-128}
[ "${T_SHORTLIST:-0}" != 0 ] && prof profile_shortlist10 ${T_SHORTLIST} --param ransac.object_shortlist=10
if [ "${T_BENCH:-0}" != 0 ]; then
  t0=$(date +%s)
  timeout ${T_BENCH} python3 bench_estimator.py --runs ${RUNS:-10000} --steps ${STEPS:-5} --estimators bricppf \
    --chunk 64 --repeats 5 --reference-steps 0 --out "$OUT/bench.md" > "$OUT/bench.log" 2>&1
  stamp "bench_estimator (rc $?)" $t0
fi
true
