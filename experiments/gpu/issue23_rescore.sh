#!/usr/bin/env bash
# Issue 23: BRICPPF's rescore_top (lines 11-14 draw the new particles from the M best Batch RANSAC
# hypotheses by eq. 6, weighed as particles) at paper scale, on the offline GPU machine from the
# repository root with ./wheels carried:  OUT=/some/folder bash experiments/gpu/issue23_rescore.sh
# underwater6 (certified free space, 20 runs per object, STEPS6 = 10 steps) with M = 64, then the
# no-regression figures with it: Fig. 18, Fig. 17 (ground), Fig. 16 and Fig. 15 (underwater,
# certified, STEPS15 = 20 steps). Each has its own limit (0 skips it) and is packed into $OUT/NAME.tgz when it ends;
# a run cut by its limit keeps its finished chunks' CSVs. The same figures without it (M = 0) are
# paper/*_g200_h100 (H100, full float32, 2026-12-22).
source experiments/gpu/common.sh
M="estimator.rescore_top=${M:-64}"
[ "${T_UW6:-100}" != 0 ] && run_packed underwater6_rescore ${T_UW6:-100} experiment=underwater6 scale=paper free_space=certified experiment.n_steps=${STEPS6:-10} experiment.chunk=60 $M
[ "${T_18:-90}" != 0 ] && run_packed fig18_rescore ${T_18:-90} experiment=fig18 scale=paper experiment.chunk=50 $M
[ "${T_17:-90}" != 0 ] && run_packed fig17_rescore ${T_17:-90} experiment=fig17 scale=paper experiment.chunk=50 $M
[ "${T_16:-120}" != 0 ] && run_packed fig16_rescore ${T_16:-120} experiment=fig16 scale=paper free_space=certified experiment.n_runs=20 experiment.chunk=50 $M
[ "${T_15:-100}" != 0 ] && run_packed fig15_rescore ${T_15:-100} experiment=fig15 scale=paper free_space=certified experiment.n_steps=${STEPS15:-20} experiment.chunk=60 $M
true
