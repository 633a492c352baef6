# @package _global_
# Fig. 14: BRICPPF (3,000 RANSAC samples per step) against Batch RANSAC case d (100,000),
# Pitcher, underwater, 45 objects, 20 runs x 40 steps.
defaults:
  - override /db: paper45
  - override /sensor: underwater
  - override /exploration: random
experiment:
  name: fig14
  title: "Fig. 14: BRICPPF vs Batch RANSAC case d, Pitcher, underwater"
  objects: [pitcher]
  n_runs: 20
  n_steps: 40
  chunk: 20
  pose_offset: 0.05
  variants:
    - {label: BRICPPF, estimator: {name: bricppf}}
    - {label: "Batch RANSAC case d", estimator: {name: batch_ransac, case: d, ransac: {triplet_batch: 10}}}
  paper:
    - "BRICPPF: about 90 % recognition after 20 steps, more than double Batch RANSAC's; pose error below 0.5 cm."
    - "Batch RANSAC case d: unstable recognition, pose error around 1 cm at the end."
    - "Time per step: BRICPPF 19-80 s on a quad-core i7 (steps 1-40), comparable to case d."
