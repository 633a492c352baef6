#!/usr/bin/env bash
# GPU numbers of issue 20 (compile time, first vs second process; Fig. 17 at paper scale with the
# refactored code). Run on the offline GPU machine from the repository root, with the wheels of
# ../shared/gpu/fetch_wheels.sh in ./wheels:   OUT=/some/folder bash experiments/gpu/issue20.sh
set -euo pipefail
: "${OUT:?set OUT to a folder for the results}"
pip install -q --no-deps --target /tmp/site wheels/*.whl 2>&1 | tail -2 || true
export PYTHONPATH=/tmp/site:$PWD TACTILE_JAX_CACHE=/tmp/tjc
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/card.txt"
t0=$(date +%s)
python3 -m tactile_jax.db build --objects paper45 -q
echo "db build: $(( $(date +%s) - t0 )) s" | tee "$OUT/timings.txt"
t0=$(date +%s)
python3 experiments/bench_compile.py --setting paper --chunk 20 --steps 3 --out "$OUT/compile_gpu.md"
echo "bench_compile: $(( $(date +%s) - t0 )) s" | tee -a "$OUT/timings.txt"
cat "$OUT/compile_gpu.md"
# Fig. 17 at the paper's estimator settings, twice in two processes: the second reads the first's
# compiled programs from the persistent cache. RUNS (default 4 per object, chunks of 4) keeps the
# call inside the device machine's 10 minutes; RUNS=20 CHUNK=20 is the paper's protocol.
RUNS=${RUNS:-4}; CHUNK=${CHUNK:-4}
for pass in 1 2; do
  t0=$(date +%s)
  python3 -m experiments.run experiment=fig17 scale=paper experiment.n_runs=$RUNS experiment.chunk=$CHUNK \
    hydra.run.dir="$OUT/fig17_pass$pass" \
    > "$OUT/fig17_pass$pass.log" 2>&1 || { tail -30 "$OUT/fig17_pass$pass.log"; exit 1; }
  echo "fig17 pass $pass: $(( $(date +%s) - t0 )) s" | tee -a "$OUT/timings.txt"
done
tail -15 "$OUT/fig17_pass1.log"
