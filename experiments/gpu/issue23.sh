#!/usr/bin/env bash
# Paper-scale figures of issue 23 with the certified free space (conf/free_space/certified.yaml)
# beside the paper's, on the offline GPU machine, from the repository root, with the wheels of
# ../shared/gpu/fetch_wheels.sh in ./wheels:   OUT=/some/folder bash experiments/gpu/issue23.sh
# Each figure folder goes to $OUT/<fig>_<free_space>; summaries and figures are small enough to
# come back whole. Run experiments/paper_table.py on $OUT afterwards.
set -euo pipefail
: "${OUT:?set OUT to a folder for the results}"
pip install -q --no-deps --target /tmp/site wheels/*.whl 2>&1 | tail -2 || true
export PYTHONPATH=/tmp/site:$PWD TACTILE_JAX_CACHE=/tmp/tjc
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/card.txt"
python3 -m tactile_jax.db build --objects paper45 -q
python3 -m tactile_jax.db build --objects paper5 -q
for fig in ${FIGS:-fig16 fig15 fig18 fig17 underwater6}; do
  for fs in certified paper; do
    t0=$(date +%s)
    python3 -m experiments.run experiment=$fig scale=paper free_space=$fs hydra.run.dir="$OUT/${fig}_$fs" \
      > "$OUT/${fig}_$fs.log" 2>&1 || { tail -30 "$OUT/${fig}_$fs.log"; exit 1; }
    rm -rf "$OUT/${fig}_$fs/records"          # the per-run rows: large; summary.* keep the tables
    echo "$fig $fs: $(( $(date +%s) - t0 )) s" | tee -a "$OUT/timings.txt"
  done
done
