"""tactile-jax: haptic object recognition and 6-DoF localization in JAX.

The public API. Experiments and notebooks import only from here.

Database (§4.2):
    db = tactile_jax.load_database("paper45")      # built once, then cached
    db.summary()
Geometry kernels (jit, vmap-friendly, one point or one cloud at a time):
    field_distance, field_nearest, fpfh, estimate_normals, radius_neighbors, ray_cast
"""

from .geometry import (FPFH_DIM, DistanceField, Triangles, build_distance_field, estimate_normals,
                       field_distance, field_nearest, fpfh, orient_normals, radius_neighbors,
                       radius_neighbors_kdtree, ray_cast, ray_cast_many, spfh,
                       triangles_from_mesh, voxel_filter)
from .objects import (S_OBJ_MAX, SUBSETS, DatabaseParams, LoadOptions, LoadReport, MeshLoadError,
                      ObjectDatabase, ScannerConfig, build_database, default_cache_dir,
                      display_name, load_cached, load_database, load_folder, load_mesh,
                      make_object, make_subset, object_names)

__version__ = "0.1.0"

__all__ = [name for name in dir() if not name.startswith("_")]
