# @package _global_
# Fig. 13: Batch RANSAC alone with (N, R) cases a-d, Pitcher, underwater, 45 objects,
# 50 runs x 40 steps.
defaults:
  - override /db: paper45
  - override /sensor: underwater
  - override /exploration: random
experiment:
  name: fig13
  title: "Fig. 13: Batch RANSAC cases a-d, Pitcher, underwater"
  objects: [pitcher]
  n_runs: 50
  n_steps: 40
  chunk: 50
  pose_offset: 0.05
  variants:
    - {label: "case a (3,000)", estimator: {name: batch_ransac, case: a}}
    - {label: "case b (10,000)", estimator: {name: batch_ransac, case: b}}
    - {label: "case c (25,000)", estimator: {name: batch_ransac, case: c}}
    - {label: "case d (100,000)", estimator: {name: batch_ransac, case: d, ransac: {triplet_batch: 10}}}
  paper:
    - "Recognition rates rise with the explored surface and with N x R, but stay unstable and only moderate even for case d (100,000 samples)."
    - "Time per step on a quad-core i7: 2-8 s (case a), 8-25 s (b), 12-40 s (c), 35-100 s (d)."
