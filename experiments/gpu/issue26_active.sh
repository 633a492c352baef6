#!/usr/bin/env bash
# One device call for issue 26 (on the offline GPU machine, from the repository root, with
# ./wheels carried):  OUT=/some/folder bash experiments/gpu/issue26_active.sh
# experiment=active (random, cone, info_gain) on Fig. 17's protocol (ground) and on Fig. 15's
# (underwater), each with its own time limit (T_ACTIVE, T_ACTIVE_UW seconds), so that what
# finished comes back (0 skips one). RUNS / STEPS set the size (paper: 20 runs; 20 steps ground, 40 underwater);
# FREE_UW the underwater free space (certified, Fig. 15's best setting; paper for the paper's).
# EXTRA adds hydra overrides to both, e.g. one strategy only, whose two others ran in an earlier
# call on the same code: EXTRA="exploration=info_gain experiment.variants=[{label:info_gain}]".
source experiments/gpu/common.sh
[ "${T_ACTIVE:-260}" != 0 ] && run_packed active_ground ${T_ACTIVE:-260} experiment=active experiment.n_runs=${RUNS:-20} \
  experiment.n_steps=${STEPS:-20} experiment.chunk=60 ${EXTRA:-}
[ "${T_ACTIVE_UW:-200}" != 0 ] && run_packed active_underwater ${T_ACTIVE_UW:-200} experiment=active sensor=underwater free_space=${FREE_UW:-certified} \
  "experiment.objects=[cuboid,nut,sphere]" experiment.n_runs=${RUNS:-20} \
  experiment.n_steps=${STEPS_UW:-40} experiment.chunk=60 ${EXTRA:-}
true
