#!/usr/bin/env bash
# One device call for issue 24, whole-object verification (offline GPU machine, repository root,
# ./wheels carried):   OUT=/some/folder bash experiments/gpu/issue24_verify.sh
# 1. Fig. 20 at paper scale, the variant with the presses' free space only (the paper's and the
#    contacts-only verification ran on 2026-12-23: experiments/results/paper/fig20_verify_h100);
#    its first call scans the edges20 part database (300 steps per object); T_20 seconds.
# 2. Fig. 19 at paper scale, the paper's parts and the verification with free space (its top five
#    ranked in the context of the recognised object); T_19 seconds.
export DB=edges20
source experiments/gpu/common.sh
FREE='{label: "parts + verification + free space", estimator: {name: parts, verify: true, free_lam: 0.02}}'
run_packed fig20 ${T_20:-240} experiment=fig20 scale=paper "experiment.variants=[$FREE]"
run_packed fig19 ${T_19:-300} experiment=fig19 scale=paper experiment.n_runs=20 experiment.chunk=20 \
  "experiment.variants=[{label: parts, estimator: {name: parts}}, $FREE]"
true
