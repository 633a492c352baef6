# @package _global_
# Fig. 13 with the paper's Batch RANSAC (§4.3.2) as written: the best hypotheses are not polished
# by ICP before they are ranked (ransac.refine_top: 0; ours polishes the best 16). Cases a-d,
# Pitcher, underwater, 45 objects, 50 runs x 40 steps. Its case d is also Fig. 14's Batch RANSAC,
# to set beside Fig. 14's BRICPPF (the same object, profile and poses).
defaults:
  - override /db: paper45
  - override /sensor: underwater
  - override /exploration: random
experiment:
  name: fig13_paper
  title: "Fig. 13, the paper's Batch RANSAC (no ICP polish): cases a-d, Pitcher, underwater"
  objects: [pitcher]
  n_runs: 50
  n_steps: 40
  chunk: 50
  pose_offset: 0.05
  variants:
    - {label: "case a (3,000), paper", estimator: {name: batch_ransac, case: a, ransac: {refine_top: 0}}}
    - {label: "case b (10,000), paper", estimator: {name: batch_ransac, case: b, ransac: {refine_top: 0}}}
    - {label: "case c (25,000), paper", estimator: {name: batch_ransac, case: c, ransac: {refine_top: 0}}}
    - {label: "case d (100,000), paper", estimator: {name: batch_ransac, case: d, ransac: {triplet_batch: 10, refine_top: 0}}}
  paper:
    - "Recognition rates rise with the explored surface and with N x R, but stay unstable and only moderate even for case d (100,000 samples)."
    - "Fig. 14: BRICPPF reaches more than double case d's recognition."
