db:
  objects: edges20
  folder: null
  params:
    fine_res: 0.0025
    coarse_res: 0.0045
    normal_radius: 0.007
    feature_radius: 0.01
    field_resolution: 64
  parts:
    n_steps: 60
    surface_radius: 0.012
    split:
      enabled: true
      radius: 0.008
      max_angle: 0.436
      min_linearity: 0.9
sensor:
  profile: ground
  pads: 324
exploration:
  strategy: edges
  follow:
    step: 0.01
    merge_dist: 0.004
    stop_compression: 0.0025
    align_iters: 2
estimator:
  name: parts
  n_regions: 4
  region_radius: 0.015
  top_k: 5
  part_memory: true
  bricppf:
    n_particles: 100
    psi: 0.8
  fitting:
    n_init: 100
    t_matches: 50
    n_rounds: 100
    q_tries: 50
    k_tries: 100
    overlap_frac: 0.3
    quality_index: -0.000625
    match_temperature: 1.0
    balance: 1.0
    distinct_weight: 1.0
experiment:
  name: fig20
  title: 'Fig. 20: recognition by parts, 20-object edge database'
  objects:
  - pitcher
  - teapot
  - martini_glass
  n_runs: 3
  n_steps: 10
  chunk: 3
  pose_offset: 0.05
  variants: null
  paper:
  - 80-100 % recognition in 15-20 exploration steps; pose error below 1 cm.
seed: 0
