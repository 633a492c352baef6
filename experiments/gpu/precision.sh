#!/usr/bin/env bash
# One device call after the switch to full float32 matmuls (tactile_jax/__init__.py), from the
# repository root of the offline GPU machine with ./wheels carried:
#   OUT=/some/folder bash experiments/gpu/precision.sh
# 1. experiments/precision_check.py: poses, feature pruning and the edges20 part scan under JAX's
#    GPU default (TensorFloat32) and under full float32 (T_PREC seconds);
# 2. Fig. 20 at paper scale (its part database scanned anew, T_20), then Fig. 18 (T_18) and
#    Fig. 19 with 20 runs per object (T_19), each with its own limit (0 skips it).
DB=${DB:-edges20}
source experiments/gpu/common.sh
t0=$(date +%s)
[ "${T_PREC:-150}" != 0 ] && timeout ${T_PREC:-150} python3 experiments/precision_check.py --out "$OUT/precision.md" > "$OUT/precision.log" 2>&1
stamp "precision_check" $t0
[ "${T_20:-170}" != 0 ] && run_figure fig20 ${T_20:-170} experiment=fig20 scale=paper experiment.chunk=20
[ "${T_18:-100}" != 0 ] && run_figure fig18 ${T_18:-100} experiment=fig18 scale=paper experiment.chunk=60
[ "${T_19:-0}" != 0 ] && run_figure fig19 ${T_19} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20
cp "$TACTILE_JAX_CACHE"/parts-*.json "$OUT/" 2>/dev/null
true
