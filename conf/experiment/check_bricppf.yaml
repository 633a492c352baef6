# @package _global_
# The end-to-end check of the estimator (issue 4): BRICPPF with paper parameters against Batch
# RANSAC alone (case a), ground profile, 45 objects, random pad-first grasps, 20 runs x 10 steps
# for Pitcher, Cuboid, Sphere and Nut. BRICPPF should recognise >= 90 % at step 10, Batch RANSAC
# visibly less. About 30-60 min on a 2-core CPU (experiments/results/recognition_check/).
defaults:
  - override /db: paper45
  - override /sensor: ground
  - override /exploration: random
experiment:
  name: check_bricppf
  title: "BRICPPF vs Batch RANSAC alone, ground, 45 objects"
  objects: [pitcher, cuboid, sphere, nut]
  n_runs: 20
  n_steps: 10
  chunk: 20
  pose_offset: 0.05
  variants:
    - {label: BRICPPF, estimator: {name: bricppf}}
    - {label: "Batch RANSAC (case a)", estimator: {name: batch_ransac, case: a}}
  paper:
    - "Fig. 17 (ground, 45 objects, BRICPPF): 80-100 % recognition after 5-7 exploration steps."
    - "Batch RANSAC alone is unstable and lower (Fig. 13-14)."
