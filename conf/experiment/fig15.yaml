# @package _global_
# Fig. 15: BRICPPF on Cuboid, Nut and Sphere, underwater, 45 objects, 20 runs x 40 steps.
defaults:
  - override /db: paper45
  - override /sensor: underwater
  - override /exploration: random
  - override /estimator: bricppf
  # the free space that proves what it says (conf/free_space/certified.yaml): the underwater
  # figures meet the paper with it at paper scale (experiments/results/paper_scale.md);
  # free_space=paper gives the paper's eq. 9 and 4 cm cubes
  - override /free_space: certified
experiment:
  name: fig15
  title: "Fig. 15: BRICPPF, Cuboid, Nut and Sphere, underwater"
  objects: [cuboid, nut, sphere]
  n_runs: 20
  n_steps: 40
  chunk: 20
  pose_offset: 0.05
  variants: null
  paper:
    - "80-100 % recognition after 15-20 steps; pose error well below 1 cm for all objects."
