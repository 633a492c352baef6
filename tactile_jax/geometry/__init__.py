"""Geometry kernels: SE(3), voxel filter, neighbourhoods, normals, FPFH, distance fields, ray casting."""

from .distance_field import (DistanceField, build_distance_field, field_distance, field_inside, field_nearest,
                             field_surfel_distance,
                             point_areas, winding_numbers)
from .descriptors import PFH_DIM, SPIN_DIM, pfh, spin_image
from .fpfh import FPFH_DIM, fpfh, spfh
from .neighbors import radius_neighbors, radius_neighbors_kdtree
from .normals import estimate_normals, orient_normals
from .raycast import Triangles, ray_cast, ray_cast_many, triangles_from_mesh
from . import se3
from .se3 import inverse, kabsch, make_pose, so3_exp, so3_log, transform
from .voxel import voxel_filter
from . import vec
from .vec import sq_distances
