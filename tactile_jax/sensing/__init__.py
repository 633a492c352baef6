"""The simulated tactile gripper: MJCF/MJX model, contact physics (approach, Close Fingers, foam
compression), the sensor model (eq. 1-3), tactile edge detection (§5.1) and the fusion of
contacts and free space."""

from .gripper import FINGERS, LINKS, PAD_72, PAD_324, Gripper, PadSpec
from .sensor_model import (GROUND, PROFILES, UNDERWATER, UNDERWATER6, SensorProfile, contact_points_pad,
                           contact_points_world, read_pads, signal)
from .contact import Grasp, approach, close_fingers, pad_compression, sensels_inside
from .world import TrueGeometry, build_true_geometry, sdf, true_geometry_from_database
from .fusion import ContactCloud, Occupancy, free_space_cloud
from .edges import (EdgeImage, EdgeParams, PadEdges, canny, edge_endpoints, hysteresis, non_max_suppression,
                    pad_edges, pad_pitch, smooth3, sobel)
from .edge_segments import EdgeSplitParams, local_directions, split_at_corners
