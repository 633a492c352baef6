# Sourced by the device scripts of this folder, from the repository root on the offline GPU
# machine: installs the carried ./wheels, sets the caches, records the card in $OUT/card.txt,
# defines stamp NAME T0 (appends the seconds since T0 to $OUT/timings.txt) and builds paper45.
set -uo pipefail
: "${OUT:?set OUT to a folder for the results}"
pip install -q --no-deps --target /tmp/site wheels/*.whl 2>&1 | tail -2 || true
export PYTHONPATH=/tmp/site:$PWD TACTILE_JAX_CACHE=/tmp/tjc PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/card.txt"
stamp() { echo "$1: $(( $(date +%s) - $2 )) s" | tee -a "$OUT/timings.txt"; }
t0=$(date +%s); python3 -m tactile_jax.db build --objects paper45 -q > "$OUT/db.log" 2>&1; stamp "db build paper45" $t0
