#!/usr/bin/env bash
# Issue 25, point 3 (open set) on the offline GPU machine, from the repository root, with
# .gpu carried: its site.tar.xz (bash experiments/gpu/wheels.sh) and pybullet's 20 random
# objects in .gpu/pybullet/random_000-019 (python -m tactile_jax.db fetch --kind random --count 20
# --dest .gpu/pybullet/random_000-019):
#   OUT=/some/folder bash experiments/gpu/issue25.sh
# RUNS (20) runs per object, chunks of CHUNK (60: three objects of 20 runs; at most 64, Batch
# RANSAC's 32-bit candidate ranking) runs; PROFILES (ground underwater), each with its own limit
# of T_OS (400) seconds. Brings back per profile the Markdown, JSON, figure, summary and runs.csv
# (experiments/open_set_floor.py --runs reads it). EXTRA adds hydra overrides (e.g. underwater at 20
# steps: PROFILES=underwater EXTRA="free_space=certified experiment.n_steps=20").
DB=${DB:-none} source experiments/gpu/common.sh
mkdir -p /tmp/tjc/pybullet && cp -r .gpu/pybullet/random_000-019 /tmp/tjc/pybullet/
# the mixed database (paper45 + the 20), one CPU process per core
t0=$(date +%s); python3 -m tactile_jax.db build --objects paper45 --folder /tmp/tjc/pybullet/random_000-019 \
  --jobs 0 -q > "$OUT/db.log" 2>&1; stamp "db build paper45+random_000-019" $t0
RUNS=${RUNS:-20}; CHUNK=${CHUNK:-60}
for prof in ${PROFILES:-ground underwater}; do
  t0=$(date +%s)
  timeout ${T_OS:-400} python3 experiments/open_set.py --out "/tmp/os_$prof" --results "$OUT/open_set_$prof.md" sensor=$prof \
    experiment.n_runs=$RUNS experiment.chunk=$CHUNK db.jobs=0 ${EXTRA:-} > "$OUT/open_set_$prof.log" 2>&1
  stamp "open set $prof (rc $?)" $t0
  for f in open_set.json open_set.png summary.md runs.csv; do
    [ -f "/tmp/os_$prof/$f" ] && cp "/tmp/os_$prof/$f" "$OUT/${prof}_$f"
  done
done
true
