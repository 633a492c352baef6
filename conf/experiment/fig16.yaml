# @package _global_
# Fig. 16: BRICPPF with the 5-object database, underwater, four objects, 50 runs x 40 steps.
defaults:
  - override /db: paper5
  - override /sensor: underwater
  - override /exploration: random
  - override /estimator: bricppf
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
