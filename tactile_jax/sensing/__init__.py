"""The simulated tactile gripper: MJCF/MJX model, Close Fingers, tactile images, sensor model."""

from .gripper import FINGERS, LINKS, PAD_72, PAD_324, Gripper, PadSpec
from .tactile import (GROUND, PROFILES, UNDERWATER, Grasp, SensorProfile, approach, close_fingers,
                      contact_points_pad, contact_points_world, pad_compression, read_pads, signal)
from .world import TrueGeometry, build_true_geometry, sdf, true_geometry_from_database
from .fusion import ContactCloud, Occupancy, free_space_cloud
