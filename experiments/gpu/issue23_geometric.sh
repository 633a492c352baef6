#!/usr/bin/env bash
# Issue 23: Batch RANSAC's geometric registrations (ransac.geometric_registrations, G of the R =
# 200 registrations per triplet) at paper scale, on the offline GPU machine from the repository
# root with ./wheels carried:  OUT=/some/folder bash experiments/gpu/issue23_geometric.sh
# Fig. 18 and Fig. 17 (ground) and Fig. 16 (underwater, certified free space) with G = 200, then
# Fig. 18 with G = 100; each figure has its own limit and is packed into $OUT/NAME.tgz as soon as
# it ends, so that what finished comes back when the call runs out.
source experiments/gpu/common.sh
G="estimator.ransac.geometric_registrations"
run_packed fig18_g200 ${T_18:-90} experiment=fig18 scale=paper experiment.chunk=50 $G=200
run_packed fig17_g200 ${T_17:-90} experiment=fig17 scale=paper experiment.chunk=50 $G=200
run_packed fig16_g200 ${T_16:-120} experiment=fig16 scale=paper free_space=certified experiment.n_runs=20 experiment.chunk=50 $G=200
run_packed fig18_g100 ${T_18B:-80} experiment=fig18 scale=paper experiment.chunk=50 $G=100
true
