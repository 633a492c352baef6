#!/usr/bin/env bash
# Issue 25, points 4-5 on the offline GPU machine, from the repository root, with ./wheels and
# pybullet's random objects 0-499 in ./.gpu/pybullet/random_000-499 carried, or packed as
# ./.gpu/pybullet.tgz (python -m tactile_jax.db fetch --kind random --count 500 --dest
# .gpu/pybullet/random_000-499; tar czf .gpu/pybullet.tgz -C .gpu pybullet):
#   OUT=/some/folder bash experiments/gpu/issue25_scale.sh
# experiments/scale.py at SIZES (1000,200: the CPU has the 45-object row), OBJECTS (10) paper45
# objects × RUNS (20) runs × STEPS (20) steps, in chunks of CHUNK (20: at 1,000 objects the
# per-object pruning holds 45 × O × 7,219 feature distances, 1.3 GB, per run), the builds in one
# CPU process per core; T_SCALE (480) seconds in all (scale.json is written after every size, so
# what finished comes back). EXTRA: hydra overrides of the runs (EXTRA="estimator.ransac.n_registrations=2000"
# with CHUNK=5, or EXTRA="estimator.transfer_top=4 estimator.transfer_k=8"); SCALE_OUT: the results folder on the device (/tmp/scale; a second setting on a
# warm machine, whose cache keeps the databases, wants its own).
source experiments/gpu/common.sh
# the meshes may travel as one tar (wheels, the tree and 500 loose meshes exceed the 64 MiB carry):
# python -m tactile_jax.db fetch ... then tar czf .gpu/pybullet.tgz -C .gpu pybullet
if [ ! -d .gpu/pybullet/random_000-499 ] && [ -f .gpu/pybullet.tgz ]; then tar xzf .gpu/pybullet.tgz -C .gpu; fi
mkdir -p /tmp/tjc/pybullet
cp -r .gpu/pybullet/random_000-499 /tmp/tjc/pybullet/
mkdir -p /tmp/tjc/pybullet/random_000-099
for i in $(seq -f "%03g" 0 99); do cp .gpu/pybullet/random_000-499/random_$i.stl /tmp/tjc/pybullet/random_000-099/; done
# SETTINGS="label:overrides;label:overrides" runs several settings one after another on the same
# builds, each with T_SCALE seconds, into /tmp/scale_<label> and $OUT/scale_<label>.{json,md,log,tgz}
# (SETTINGS="t4:estimator.transfer_top=4;t8k16:estimator.transfer_top=8 estimator.transfer_k=16");
# without it, one run of EXTRA into SCALE_OUT and $OUT/scale.{json,md,log}, scale_out.tgz.
run_scale() {  # label ("" for the single run), overrides
  local label=$1 extra=$2 so sfx t0
  if [ -n "$label" ]; then so=/tmp/scale_$label; sfx=_$label; else so=${SCALE_OUT:-/tmp/scale}; sfx=""; fi
  t0=$(date +%s)
  timeout ${T_SCALE:-480} python3 experiments/scale.py --sizes ${SIZES:-1000,200} --objects ${OBJECTS:-10} \
    --runs ${RUNS:-20} --steps ${STEPS:-20} --jobs 0 --out $so -q experiment.chunk=${CHUNK:-20} \
    $extra > "$OUT/scale$sfx.log" 2>&1
  stamp "scale$sfx (rc $?)" $t0
  cp $so/scale.json "$OUT/scale$sfx.json" 2>/dev/null; cp $so/scale.md "$OUT/scale$sfx.md" 2>/dev/null
  # everything else as one archive (a call brings back a limited number of files): the figure,
  # each size's summary and runs.csv, or, for a size cut by T_SCALE, its finished chunks' records
  # (CSVs: one per chunk that ended); no NPZ. A second call on the same warm machine with the same
  # folder resumes a cut size from those records (and a cut build from its kept objects).
  tar czf "$OUT/scale${sfx:-_out}.tgz" --exclude='*.npz' -C "$(dirname $so)" "$(basename $so)" 2>/dev/null
}
if [ -n "${SETTINGS:-}" ]; then
  IFS=';' read -ra settings <<< "$SETTINGS"
  for s in "${settings[@]}"; do run_scale "${s%%:*}" "${s#*:}"; done
else
  run_scale "" "${EXTRA:-}"
fi
true
