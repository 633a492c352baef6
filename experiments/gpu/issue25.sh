#!/usr/bin/env bash
# Issue 25, point 3 (open set) on the offline GPU machine, from the repository root, with
# .gpu carried: its site.tar.xz (bash experiments/gpu/wheels.sh) and pybullet's 20 random
# objects in .gpu/pybullet/random_000-019 (python -m tactile_jax.db fetch --kind random --count 20
# --dest .gpu/pybullet/random_000-019):
#   OUT=/some/folder bash experiments/gpu/issue25.sh
# RUNS (20) runs per object, chunks of CHUNK (60: three objects of 20 runs; at most 64, Batch
# RANSAC's 32-bit candidate ranking) runs; PROFILES (ground underwater), each with its own limit
# of T_OS (400) seconds. Brings back per profile the Markdown, JSON, figure, summary and runs.csv.gz
# (experiments/open_set_floor.py --runs reads it). EXTRA adds hydra overrides (e.g. underwater at 20
# steps: PROFILES=underwater EXTRA="free_space=certified experiment.n_steps=20"; with the
# wrist-corrected fit recorded: EXTRA="... +fusion.grasp_ids=true").
DB=${DB:-none} source experiments/gpu/common.sh
# (or the first 20 of .gpu/pybullet.tgz's random_000-499, which experiments/gpu/issue25_scale.sh carries)
mkdir -p /tmp/tjc/pybullet/random_000-019
if [ -d .gpu/pybullet/random_000-019 ]; then cp -r .gpu/pybullet/random_000-019 /tmp/tjc/pybullet/
else
  [ -d .gpu/pybullet/random_000-499 ] || tar xzf .gpu/pybullet.tgz -C .gpu
  for i in $(seq -f "%03g" 0 19); do cp .gpu/pybullet/random_000-499/random_$i.* /tmp/tjc/pybullet/random_000-019/; done
fi
# the mixed database (paper45 + the 20), one CPU process per core
t0=$(date +%s); python3 -m tactile_jax.db build --objects paper45 --folder /tmp/tjc/pybullet/random_000-019 \
  --jobs 0 -q > "$OUT/db.log" 2>&1; stamp "db build paper45+random_000-019" $t0
RUNS=${RUNS:-20}; CHUNK=${CHUNK:-60}
for prof in ${PROFILES:-ground underwater}; do
  t0=$(date +%s)
  timeout ${T_OS:-400} python3 experiments/open_set.py --out "/tmp/os_$prof" --results "$OUT/open_set_$prof.md" sensor=$prof \
    experiment.n_runs=$RUNS experiment.chunk=$CHUNK db.jobs=0 ${EXTRA:-} > "$OUT/open_set_$prof.log" 2>&1
  stamp "open set $prof (rc $?)" $t0
  for f in open_set.json open_set.png summary.md summary.json; do
    [ -f "/tmp/os_$prof/$f" ] && cp "/tmp/os_$prof/$f" "$OUT/${prof}_$f"
  done
  # the runs compressed (2,200 runs x 20 steps is 10 MB of CSV); cut by T_OS, the finished chunks'
  # records (CSV) instead, which a second call with the same --out resumes from
  if [ -f "/tmp/os_$prof/runs.csv" ]; then gzip -c "/tmp/os_$prof/runs.csv" > "$OUT/${prof}_runs.csv.gz"
  else tar czf "$OUT/${prof}_records.tgz" --exclude='*.npz' -C /tmp "os_$prof/records" 2>/dev/null; fi
done
true
