# @package _global_
# Fig. 17: BRICPPF in air (ground profile), Pitcher, Nut and Sphere, 45 objects, 20 runs.
defaults:
  - override /db: paper45
  - override /sensor: ground
  - override /exploration: random
  - override /estimator: bricppf
experiment:
  name: fig17
  title: "Fig. 17: BRICPPF, ground, 45-object database"
  objects: [pitcher, nut, sphere]
  n_runs: 20
  n_steps: 20
  chunk: 20
  pose_offset: 0.05
  variants: null
  paper:
    - "80-100 % recognition after only 5-7 steps; pose error well below 1 cm for all objects."
