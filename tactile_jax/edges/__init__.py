"""Edge detection on tactile images and edge following (§5.1)."""

from .detect import (EdgeImage, EdgeParams, PadEdges, canny, edge_endpoints, hysteresis,
                     non_max_suppression, pad_edges, pad_pitch, smooth3, sobel)
from .follow import (EdgeState, FollowInfo, FollowParams, PadPress, follow_edges, follow_step,
                     init_follow, merge_edges, press, press_aligned)
from .segments import EdgeSplitParams, local_directions, split_at_corners
from .congruence import (part_ambiguity, part_fit_matrix, part_fit_residual, part_surface_subsets,
                         tie_chance)
