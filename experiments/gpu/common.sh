# Sourced by the device scripts of this folder, from the repository root on the offline GPU
# machine: installs the carried ./wheels, sets the caches, records the card in $OUT/card.txt,
# defines stamp NAME T0 (appends the seconds since T0 to $OUT/timings.txt), run_figure and run_packed, and
# builds the database $DB (default paper45).
set -uo pipefail
: "${OUT:?set OUT to a folder for the results}"
# the packages come as ./wheels, or (smaller to carry) as .gpu/site.tar.xz, the same wheels
# unpacked into one site folder and compressed with xz; both are made here, at constraints.txt's
# versions, by  bash experiments/gpu/wheels.sh  (then carry [".gpu"])
if [ -f .gpu/site.tar.xz ]; then tar xJf .gpu/site.tar.xz -C /tmp
else pip install -q --no-deps --target /tmp/site wheels/*.whl 2>&1 | tail -2 || true; fi
export PYTHONPATH=/tmp/site:$PWD TACTILE_JAX_CACHE=/tmp/tjc PYTHONUNBUFFERED=1
python3 -c "import tactile_jax" > "$OUT/import.log" 2>&1 || { echo "tactile_jax does not import (see import.log): carry every wheel"; exit 1; }
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/card.txt"
stamp() { echo "$1: $(( $(date +%s) - $2 )) s" | tee -a "$OUT/timings.txt"; }
run_figure() {  # name, time limit (s), overrides...: one experiment with its own limit, so what
  # finished comes back when a later one runs out; hydra files are not brought back, nor the
  # records of a finished run (its runs.csv holds them). A run cut by its limit keeps its
  # records' CSVs (one per finished chunk: the variants that ended), without their NPZs.
  local name=$1 limit=$2; shift 2
  local t0=$(date +%s) rc
  timeout "$limit" python3 -m experiments.run "$@" hydra.run.dir="$OUT/$name" > "$OUT/$name.log" 2>&1
  rc=$?
  stamp "$name (rc $rc)" $t0
  if [ "$rc" = 0 ]; then rm -rf "$OUT/$name/records"; else find "$OUT/$name/records" -name '*.npz' -delete 2>/dev/null; fi
  rm -rf "$OUT/$name/.hydra"
}
run_packed() {  # as run_figure, then the figure's folder and log packed into $OUT/NAME.tgz (a
  # call brings back a limited number of files, and what finished must come back)
  local name=$1; run_figure "$@"
  tar czf "$OUT/$name.tgz" -C "$OUT" "$name" "$name.log" 2>/dev/null && rm -rf "$OUT/$name" "$OUT/$name.log"
}
# DB: the database built first (paper45 unless set; "none" builds nothing)
DB=${DB:-paper45}
if [ "$DB" != none ]; then
  t0=$(date +%s); python3 -m tactile_jax.db build --objects "$DB" --jobs 0 -q > "$OUT/db.log" 2>&1
  stamp "db build $DB" $t0
fi
