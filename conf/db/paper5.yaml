# The built-in 'paper5' subset of the catalog (tactile_jax.objects.catalog.SUBSETS).
objects: paper5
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
