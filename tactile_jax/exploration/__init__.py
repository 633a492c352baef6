"""Exploration strategies: random grasps (§6.1.1) and the widest unexplored cone (§4.1.3)."""

from .cone import cone_directions, cone_wrist_pose, widest_cone
from .random_grasp import look_at, random_wrist_pose
