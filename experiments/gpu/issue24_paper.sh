#!/usr/bin/env bash
# One device call for issue 24 (offline GPU machine, repository root, ./wheels carried, and
# ./.gpu/parts where an earlier call brought the part database back):
#   OUT=/some/folder bash experiments/gpu/issue24_paper.sh
# 1. Fig. 20 at paper scale (its first call scans the edges20 part database at the paper's 300
#    steps per object and computes the part fit matrix; both are cached); T_20 seconds.
# 2. Fig. 19 at paper scale on the same part database; T_19 seconds (0 skips it).
# The part database and fit matrix come back in $OUT/parts_cache.tgz: unpack it into .gpu/parts
# and carry .gpu so that the next call skips the scan.
export DB=edges20
source experiments/gpu/common.sh
mkdir -p /tmp/tjc && { [ -d .gpu/parts ] && cp .gpu/parts/* /tmp/tjc/ 2>/dev/null; true; }
run_figure fig20 ${T_20:-360} experiment=fig20 scale=paper
(cd /tmp/tjc && tar czf "$OUT/parts_cache.tgz" parts-* partfit-* 2>/dev/null) || true
[ "${T_19:-0}" != 0 ] && run_figure fig19 ${T_19} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20
(cd /tmp/tjc && tar czf "$OUT/parts_cache.tgz" parts-* partfit-* 2>/dev/null) || true
true
