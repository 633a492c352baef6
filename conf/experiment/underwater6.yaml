# @package _global_
# Beyond the paper: Fig. 15's protocol (BRICPPF on Cuboid, Nut and Sphere, 45 objects, 20 runs x
# 40 steps) with all six pads reporting contact underwater (sensor=underwater6).
defaults:
  - override /db: paper45
  - override /sensor: underwater6
  - override /exploration: random
  - override /estimator: bricppf
  # the free space that proves what it says (conf/free_space/certified.yaml): the underwater
  # figures meet the paper with it at paper scale (experiments/results/paper_scale.md);
  # free_space=paper gives the paper's eq. 9 and 4 cm cubes
  - override /free_space: certified
# six pads per grasp pin each grasp's wrist offset: the estimator corrects it (0.85 -> 0.92 at
# step 5 at paper scale on an H100; tactile_jax.BRICPPFParams.wrist_correction)
estimator:
  wrist_correction: true
experiment:
  name: underwater6
  title: "Six pads underwater: BRICPPF, Cuboid, Nut and Sphere, 45 objects"
  objects: [cuboid, nut, sphere]
  n_runs: 20
  n_steps: 40
  chunk: 20
  pose_offset: 0.05
  variants: null
  paper:
    - "§8 (expected, not measured): robust recognition within 4-5 grasps once all six sensors report underwater."
