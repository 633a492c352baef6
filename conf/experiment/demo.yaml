# @package _global_
# The default experiment (make demo): BRICPPF on four objects of the 45-object database, ground
# profile, random grasps; 8 runs x 10 steps per object (about 7 min on a 2-core CPU, install included).
experiment:
  name: demo
  title: "BRICPPF, ground, 45-object database"
  objects: [pitcher, cuboid, sphere, nut]
  n_runs: 8
  n_steps: 10
  chunk: 8
  pose_offset: 0.05
  variants: null        # null: the `estimator` group is the one variant
  paper:
    - "Fig. 17 (ground, 45 objects): 80-100 % recognition after 5-7 exploration steps."
