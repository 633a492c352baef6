# @package _global_
# Fig. 16: BRICPPF with the 5-object database, underwater, four objects, 50 runs x 40 steps.
defaults:
  - override /db: paper5
  - override /sensor: underwater
  - override /exploration: random
  - override /estimator: bricppf
  # the free space that proves what it says (conf/free_space/certified.yaml): the underwater
  # figures meet the paper with it at paper scale (experiments/results/paper_scale.md);
  # free_space=paper gives the paper's eq. 9 and 4 cm cubes
  - override /free_space: certified
experiment:
  name: fig16
  title: "Fig. 16: BRICPPF, 5-object database, underwater"
  objects: [pitcher, cuboid, nut, sphere]
  n_runs: 50
  n_steps: 40
  chunk: 50
  pose_offset: 0.05
  variants: null
  paper:
    - "80-100 % recognition after only 5 steps for all objects; pose error well below 1 cm."
