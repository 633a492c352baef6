#!/usr/bin/env bash
# eq. 5 on the stored points' disks (estimator.contact_surfel) at paper scale, beside the field's
# distance on the same runs and keys, on the offline GPU machine from the repository root with
# .gpu carried (bash experiments/gpu/wheels.sh first):  OUT=/some/folder bash experiments/gpu/issue25_surfel.sh
# Fig. 15 (underwater, certified free space, STEPS15 = 20 steps) and Fig. 17 (ground), 3 objects
# x 20 runs each, with contact_surfel true and false; T_* limits each (0 skips it); each is packed
# into $OUT/NAME.tgz when it ends, and its summary's s / run-step column times the two settings on
# the same card. EXTRA adds hydra overrides to all four.
source experiments/gpu/common.sh
for v in true false; do
  [ "${T_15:-150}" != 0 ] && run_packed fig15_surfel_$v ${T_15:-150} experiment=fig15 scale=paper free_space=certified experiment.n_steps=${STEPS15:-20} experiment.chunk=60 estimator.contact_surfel=$v ${EXTRA:-}
  [ "${T_17:-120}" != 0 ] && run_packed fig17_surfel_$v ${T_17:-120} experiment=fig17 scale=paper experiment.chunk=60 estimator.contact_surfel=$v ${EXTRA:-}
done
true
