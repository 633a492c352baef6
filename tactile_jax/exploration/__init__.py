"""Exploration strategies: random grasps (§6.1.1); widest unexplored cone and edge following next."""

from .random_grasp import look_at, random_wrist_pose
