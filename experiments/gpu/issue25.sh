#!/usr/bin/env bash
# Issue 25, point 3 (open set) on the offline GPU machine, from the repository root, with the
# wheels of ../shared/gpu/fetch_wheels.sh in ./wheels and pybullet's 20 random objects in
# ./.gpu/pybullet/random_000-019 (python -m tactile_jax.db fetch --kind random --count 20 --dest ...):
#   OUT=/some/folder bash experiments/gpu/issue25.sh
# RUNS (20) runs per object, chunks of CHUNK (60: three objects of 20 runs; at most 64, Batch
# RANSAC's 32-bit candidate ranking) runs; PROFILES (ground underwater).
set -euo pipefail
: "${OUT:?set OUT to a folder for the results}"
pip install -q --no-deps --target /tmp/site wheels/*.whl 2>&1 | tail -2 || true
export PYTHONPATH=/tmp/site:$PWD TACTILE_JAX_CACHE=/tmp/tjc
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/card.txt"
mkdir -p /tmp/tjc/pybullet && cp -r .gpu/pybullet/random_000-019 /tmp/tjc/pybullet/
RUNS=${RUNS:-20}; CHUNK=${CHUNK:-60}
for prof in ${PROFILES:-ground underwater}; do
  t0=$(date +%s)
  python3 experiments/open_set.py --out "/tmp/os_$prof" --results "$OUT/open_set_$prof.md" sensor=$prof \
    experiment.n_runs=$RUNS experiment.chunk=$CHUNK > "$OUT/open_set_$prof.log" 2>&1 || { tail -30 "$OUT/open_set_$prof.log"; exit 1; }
  cp /tmp/os_$prof/open_set.json "$OUT/open_set_$prof.json"; cp /tmp/os_$prof/open_set.png "$OUT/open_set_$prof.png"
  echo "open set $prof: $(( $(date +%s) - t0 )) s" | tee -a "$OUT/timings.txt"
done
