"""Exploration strategies: random grasps (§6.1.1-6.1.2), the widest unexplored cone (§4.1.3),
edge following with cone jumps (§5.1-5.2), the part-database scan and its cache, and (beyond the
paper) next-best touch: the grasp of largest expected information gain (:mod:`.info_gain`).

Palm-first wrist poses (:func:`random_wrist_pose`, :func:`cone_wrist_pose`) approach along the
wrist's z axis; pad-first plans (:func:`random_pad_grasp`, :func:`cone_pad_grasp`) steer a
chosen tactile pad onto the surface, as the paper's operator and coarse exploration do.
"""

from .cone import cone_directions, cone_wrist_pose, widest_cone
from .random_grasp import look_at, random_wrist_pose
from .surface_grasp import (GraspPlan, along_z, cone_pad_grasp, line_surface_targets, plan_pad_grasp,
                            steer_until_contact,
                            random_pad_grasp, random_surface_targets)
from .edge_following import (EdgeState, FollowInfo, FollowParams, PadPress, follow_edges, follow_step,
                             init_follow, merge_edges, press, press_aligned)
from .info_gain import (InfoGainChoice, InfoGainParams, distinct_hypotheses, expected_information_gain,
                        info_gain_pad_grasp, plan_gain, predicted_log_likelihood)
from .edge_scan import (PartScanParams, ScanInfo, ScanState, build_part_database, command_jump, disagreement_jump,
                        finish_jump,
                        jump_pose, load_part_database, needs_jump, part_jump, scan_by_edges, scan_step,
                        sweep_instead)
