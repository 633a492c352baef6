#!/usr/bin/env bash
# Issue 25: do chunks larger than 64 runs raise the whole-run rate? At today's defaults a 64-run
# chunk uses 4 GiB of an H200's 139 (2026-12-24), and the chunk is held at 64 by the 32-bit
# index bound of Batch RANSAC's candidate ranking (15 triplets x 200 registrations x 3 x 3000
# entries per run), not by memory; ransac.triplet_batch registers that many triplets at a time
# and so lifts the bound (bench_estimator.py --triplet-batch). On the offline GPU machine from
# the repository root with .gpu carried (bash experiments/gpu/wheels.sh first):
#   OUT=/some/folder bash experiments/gpu/issue25_chunks.sh
# CHUNKS ("64:0 192:5 384:3": chunk:triplet_batch pairs, 0 = all 15 triplets at once) at STEPS (10) steps, each its
# own compile (about 2 minutes) and at least 3 timed chunks; T_EACH (210) s per chunk size (the compile and the first chunk took 118 s at 64 runs on an H200, so 150 s was too short on 2026-12-24). The
# rows go into $OUT/bench.md as they finish.
source experiments/gpu/common.sh
cd experiments
for spec in ${CHUNKS:-64:0 192:5 384:3}; do
  c=${spec%%:*}; tb=${spec##*:}; t0=$(date +%s)
  timeout ${T_EACH:-210} python3 bench_estimator.py --runs $c --steps ${STEPS:-10} --estimators bricppf \
    --chunk $c --triplet-batch $tb --repeats 3 --reference-steps 0 --out "$OUT/bench.md" \
    > "$OUT/bench_chunk$c.log" 2>&1
  stamp "chunk $c, triplet_batch $tb (rc $?)" $t0
done
true
