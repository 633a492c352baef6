#!/usr/bin/env bash
# One device call for issues 20 and 25 (on the offline GPU machine, from the repository root, with
# ./wheels and ./.gpu/pybullet/random_000-019 carried):  OUT=/some/folder bash experiments/gpu/issue20_25.sh
# 1. Fig. 17 at paper scale twice, in two processes: the second reads the first's traced and
#    compiled programs from the persistent caches (issue 20: first call vs second call).
# 2. The open-set protocol on the ground profile (issue 25, point 3), RUNS_OS runs per object,
#    leave-one-out over paper45 at Fig. 17's shapes.
# Every step has its own time limit, so what finished comes back when a later step runs out.
source experiments/gpu/common.sh
for pass in 1 2; do
  run_figure fig17_pass$pass ${T_FIG:-200} experiment=fig17 scale=paper experiment.chunk=60
done
# the open set by leave-one-out over paper45 alone, at Fig. 17's shapes (20 steps, chunks of 60):
# the program of step 1 serves it, so nothing compiles; the pybullet unknowns need a database of
# their own (experiments/gpu/issue25.sh)
t0=$(date +%s)
timeout ${T_OS:-200} python3 experiments/open_set.py --count 0 --out /tmp/os_ground --results "$OUT/open_set_ground.md" \
  experiment.n_runs=${RUNS_OS:-5} experiment.n_steps=20 experiment.chunk=60 > "$OUT/open_set_ground.log" 2>&1
stamp "open set ground (rc $?)" $t0
cp /tmp/os_ground/open_set.json /tmp/os_ground/open_set.png "$OUT/" 2>/dev/null
gzip -c /tmp/os_ground/runs.csv > "$OUT/open_set_runs.csv.gz" 2>/dev/null
true
