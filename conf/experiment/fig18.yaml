# @package _global_
# Fig. 18: BRICPPF in air (ground profile), Pitcher, Nut and Sphere, 5-object database, 20 runs.
defaults:
  - override /db: paper5
  - override /sensor: ground
  - override /exploration: random
  - override /estimator: bricppf
experiment:
  name: fig18
  title: "Fig. 18: BRICPPF, ground, 5-object database"
  objects: [pitcher, nut, sphere]
  n_runs: 20
  n_steps: 20
  chunk: 20
  pose_offset: 0.05
  variants: null
  paper:
    - "80-100 % recognition after only 3 steps for all objects; pose error below 0.5 cm."
