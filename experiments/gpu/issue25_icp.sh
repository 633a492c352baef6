#!/usr/bin/env bash
# Issue 25: ICP on a subset of the evaluation contacts (estimator.icp_contacts) at paper scale, beside
# the default (0: all 512) on the same runs and keys, on the offline GPU machine from the repository
# root with .gpu carried (bash experiments/gpu/wheels.sh first):  OUT=/some/folder bash experiments/gpu/issue25_icp.sh
# Fig. 17 (ground, 3 objects x 20 runs x 20 steps) and Fig. 15 (underwater, certified free space,
# STEPS15 = 20 steps), each with K = ICP_CONTACTS (128) and with 0; about 90 s each on an H100 with
# its compile. T_* limits each (0 skips it); each is packed into $OUT/NAME.tgz when it ends, and
# its summary's s / run-step column times the two settings on the same card. EXTRA adds hydra
# overrides to all four (e.g. EXTRA="ransac.blocked_selection=true").
source experiments/gpu/common.sh
K=${ICP_CONTACTS:-128}
for k in $K 0; do
  [ "${T_17:-120}" != 0 ] && run_packed fig17_icp$k ${T_17:-120} experiment=fig17 scale=paper experiment.chunk=60 estimator.icp_contacts=$k ${EXTRA:-}
  [ "${T_15:-120}" != 0 ] && run_packed fig15_icp$k ${T_15:-120} experiment=fig15 scale=paper free_space=certified experiment.n_steps=${STEPS15:-20} experiment.chunk=60 estimator.icp_contacts=$k ${EXTRA:-}
done
true
