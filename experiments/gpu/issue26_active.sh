#!/usr/bin/env bash
# One device call for issue 26 (on the offline GPU machine, from the repository root, with
# ./wheels carried):  OUT=/some/folder bash experiments/gpu/issue26_active.sh
# experiment=active (random, cone, info_gain) on Fig. 17's protocol (ground) and on Fig. 15's
# (underwater), each with its own time limit (T_ACTIVE, T_ACTIVE_UW seconds), so that what
# finished comes back. RUNS / STEPS set the size (paper: 20 runs; 20 steps ground, 40 underwater).
source experiments/gpu/common.sh
run_figure active_ground ${T_ACTIVE:-260} experiment=active experiment.n_runs=${RUNS:-20} \
  experiment.n_steps=${STEPS:-20} experiment.chunk=60
run_figure active_underwater ${T_ACTIVE_UW:-200} experiment=active sensor=underwater \
  "experiment.objects=[cuboid,nut,sphere]" experiment.n_runs=${RUNS:-20} \
  experiment.n_steps=${STEPS_UW:-40} experiment.chunk=60
true
