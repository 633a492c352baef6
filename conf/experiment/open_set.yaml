# @package _global_
# Issue 25, point 3: "not in the database" answers. BRICPPF on the ground profile, random
# grasps, the paper's parameters. The database is paper45 plus 20 of pybullet's random objects
# (a mixed database), and those 20 are marked unknown: no run may answer them. Every catalog
# object's runs run twice on the same keys and poses, as given and with the object left out of
# the database (leave-one-out). The decision's threshold is chosen on the known runs alone:
#   python experiments/open_set.py                 # fetches the meshes, runs, writes open_set.md
#   python experiments/open_set.py sensor=underwater
# By hand: python -m tactile_jax.db fetch --kind random --count 20 --dest DIR, then
#   python -m experiments.run experiment=open_set db.folder=DIR
defaults:
  - override /db: paper45
  - override /sensor: ground
  - override /exploration: random
  - override /estimator: bricppf
experiment:
  name: open_set
  title: "Open set: objects left out of the database, and objects never in it"
  objects: [pitcher, cuboid, sphere, nut, teapot, martini_glass, wine_glass, mug, cup, bottle, bowl, vase,
            funnel, can_soda, can_food, wrench, hammer, bolt, washer, l_bracket, u_channel, i_beam, pipe_elbow,
            t_pipe, dumbbell, cube_6cm, cube_8cm, box_flat, hex_prism, triangular_prism, cross_prism, star_prism,
            cylinder_r2_h15, cylinder_r3_h12, cylinder_r4_h10, cylinder_r6_h8, cone_r5_h12, cone_r4_h15, frustum,
            torus, capsule, ellipsoid, hemisphere, pyramid, octahedron,
            random_000, random_001, random_002, random_003, random_004, random_005, random_006, random_007,
            random_008, random_009, random_010, random_011, random_012, random_013, random_014, random_015,
            random_016, random_017, random_018, random_019]
  n_runs: 10
  n_steps: 10
  chunk: 10
  pose_offset: 0.05
  variants: null
  open_set:
    unknown_folder: true
    leave_one_out: true
  paper:
    - "The paper assumes a closed set: every object on the table is in the database (§6)."
