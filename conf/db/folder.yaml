# A folder of user meshes (OBJ/STL/PLY/OFF/GLB). Set db.folder=/path/to/meshes on the command line.
# Add db.objects=paper45 (any catalog subset) for one mixed database: the subset's objects, then
# the folder's (names must be unique; the loading options below apply to the folder's meshes).
objects: null
folder: ???
scale: 1.0            # coordinate scale, e.g. 0.001 for millimetres
max_extent: null      # or normalise the longest side to this many metres
max_size: 1.0         # a longest side over this many metres is refused (the unit is likely wrong)
center: true
skip_bad: false
jobs: 1                  # objects built at once in CPU processes (0: one per CPU); results are the same
shard: false             # true: the database split over the local devices along an objects axis
params:
  fine_res: 0.0025
  coarse_res: 0.0045
  normal_radius: 0.007
  feature_radius: 0.010
  field_resolution: 64
  wind_resolution: 32
