# The built-in 'edges20' subset of the catalog (tactile_jax.objects.catalog.SUBSETS).
objects: edges20
folder: null
jobs: 1                  # objects built at once in CPU processes (0: one per CPU); results are the same
shard: false             # true: the database split over the local devices along an objects axis
params:
  fine_res: 0.0025        # fine cloud voxel (m): the cloud contacts are scored against (eq. 5)
  coarse_res: 0.0045      # coarse cloud voxel (m): the feature points
  normal_radius: 0.007    # PCA normal radius (m), paper §6.1.4
  feature_radius: 0.010   # FPFH radius (m), paper §6.1.4
  field_resolution: 64    # distance-field nodes per axis
  wind_resolution: 32     # winding-number nodes per axis (the inside test of free space)
parts:                    # the part database (§5.2), built from these objects by edge following
  n_steps: 300            # scan steps per object ("a few hundred iterations")
  surface_radius: 0.012   # surface points this close to an edge belong to its part (m)
  max_sweeps: 3           # a press on a face sweeps it this many times for an edge before a jump (0: the paper)
  sweep_step: 0.02        # how far each sweep moves the pad along its short axis (m)
  jump_tie: 0.1           # a jump's axis is drawn among the cones this close to the widest (rad)
  split:                  # cumulative edges split at corners: one part per edge or rim (tactile_jax.sensing.edge_segments)
    enabled: true
    radius: 0.008         # neighbourhood of each edge point's direction fit (m)
    max_angle: 0.436      # largest direction change between linked edge points (rad, 25°)
    min_linearity: 0.9    # λ₁ / trace below this marks a corner point
