#!/usr/bin/env bash
# Issue 23 underwater with the geometric registrations (G = 200), on the offline GPU machine from
# the repository root with ./wheels carried:  OUT=/some/folder bash experiments/gpu/issue23_underwater.sh
# underwater6 (six pads, Fig. 15's objects, 45 objects) for STEPS6 (10) steps, then Fig. 15 for
# STEPS15 (20) steps, both with certified free space; each packed into $OUT/NAME.tgz when it ends.
source experiments/gpu/common.sh
G="estimator.ransac.geometric_registrations"
run_packed underwater6_g200 ${T_6:-100} experiment=underwater6 scale=paper free_space=certified \
  experiment.n_steps=${STEPS6:-10} experiment.chunk=60 $G=200
run_packed fig15_g200 ${T_15:-100} experiment=fig15 scale=paper free_space=certified \
  experiment.n_steps=${STEPS15:-20} experiment.chunk=60 $G=200
true
