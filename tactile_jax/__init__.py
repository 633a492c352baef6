"""tactile-jax: haptic object recognition and 6-DoF localization in JAX.

The public API. Experiments and notebooks import only from here.

Database (§4.2):
    db = tactile_jax.load_database("paper45")      # built once, then cached
    db.summary()
Geometry kernels (jit, vmap-friendly, one point or one cloud at a time):
    field_distance, field_nearest, fpfh, estimate_normals, radius_neighbors, ray_cast
Simulated sensing (§3, §4.1), one grasp at a time (vmap over grasps):
    gripper = tactile_jax.Gripper(); world = tactile_jax.true_geometry_from_database(db)
    m = tactile_jax.measure(key, gripper, world, tactile_jax.GROUND, obj, T_world_obj, T_cmd_eef)
    fused = tactile_jax.fuse(tactile_jax.init_fused(centre), m, gripper)
Exploration: random_pad_grasp, cone_pad_grasp (pad first, as the paper), steer_until_contact;
    random_wrist_pose, cone_wrist_pose (palm first).
Estimation: log_likelihood (eq. 5-10), kabsch, icp, batch_ransac (§4.3.2) and best_hypothesis,
    bricppf_init / bricppf_step / bricppf_dead_state (Algorithm 1) with BRICPPFParams;
    estimation_reference: the NumPy/SciPy reference of one estimator step (oracle, baseline).
Runs: simulate_run(key, db, world, gripper, profile, obj, T_world_obj, RunConfig(...)), one whole
    exploration run (sensing, fusion, estimator per step) as one scan; vmap it over runs.
Experiments (§6): experiment_from_config (a composed hydra config -> ExperimentConfig),
    run_experiment (sharded over local devices, incremental, resumable), summarise,
    combine_summaries (one table over a sweep); from_dict / ConfigError for validated configs;
    descriptiveness / run_descriptiveness (Fig. A1: Spin Image, PFH, FPFH over 19 shapes).
Edges and parts (§5): canny / sobel / pad_edges on tactile images, follow_edges (edge following
    with one 324-sensel pad), scan_object / build_part_database (the part database of §5.2),
    part_fitting (Algorithms 2-3, eq. 11-12) with PartMatches / PartFittingParams,
    overlap_fraction and region_recognised (part match evaluation); parts_step: one step of
    region segmentation, BRICPPF per region against the parts, evaluation and part fitting;
    simulate_parts_run(key, part_db, world, profile, obj, T_world_obj, PartsRunConfig(...)): one
    edge-following run with recognition by parts and the feedback of Fig. 10 (vmap over runs).
    load_part_database (built once, cached); part_fit_matrix / part_ambiguity / tie_chance: which
    parts a region of another part also fits, and the top-5 rate a tie among them allows.
Metrics (§6.1.3): pose_error (capped at 4 cm, only for the right object), pose_error_symmetric
    (ADD-S), rate_ci (Wilson), mean_ci (Student t), confusion_matrix.
"""

from .geometry import (FPFH_DIM, DistanceField, Triangles, build_distance_field, estimate_normals,
                       field_distance, field_nearest, fpfh, orient_normals, radius_neighbors,
                       radius_neighbors_kdtree, ray_cast, ray_cast_many, spfh,
                       triangles_from_mesh, voxel_filter)
from .objects import (S_OBJ_MAX, SUBSETS, DatabaseParams, LoadOptions, LoadReport, MeshLoadError,
                      ObjectDatabase, ScannerConfig, build_database, default_cache_dir,
                      display_name, load_cached, load_database, load_folder, load_mesh,
                      make_object, make_subset, object_names, partial_view)

from .estimation import (PAPER_CASES, BRICPPFParams, Hypotheses, ICPInfo, Observation,
                         ParticleState, RansacParams, StepInfo, batch_ransac, icp, kabsch,
                         log_likelihood)
from .estimation import reference as estimation_reference
from .estimation import best as best_hypothesis
from .estimation import dead_state as bricppf_dead_state
from .estimation import init as bricppf_init
from .estimation import step as bricppf_step
from .metrics import (POSE_ERROR_CAP, confusion_matrix, mean_ci, pose_error, pose_error_symmetric,
                      pose_hit, symmetric_objects, symmetry_of_points,
                      rate_ci)
from .descriptiveness import descriptiveness, run_descriptiveness
from .config import ConfigError, from_dict, static_part, to_dict, traced
from .compile_cache import compilation_cache_dir, enable_compilation_cache
from .experiment import (ExperimentConfig, FolderBusy, RecordError, Variant, combine_summaries, experiment_from_config,
                         load_experiment_database, read_chunk, read_records, run_experiment,
                         run_program_stats, summarise, true_poses)
from .runs import (ESTIMATORS, STRATEGIES, PartsRunConfig, PartsRunResult, RunConfig, RunResult,
                   simulate_parts_run, simulate_run)
from .exploration import (GraspPlan, cone_directions, cone_pad_grasp, cone_wrist_pose,
                          random_pad_grasp, random_wrist_pose, steer_until_contact, widest_cone)
from .sensing import (GROUND, PAD_72, PAD_324, PROFILES, UNDERWATER, Grasp, Gripper, PadSpec,
                      SensorProfile, TrueGeometry, approach, build_true_geometry, close_fingers,
                      true_geometry_from_database)
from .sensing.fusion import ContactCloud, Occupancy, free_space_cloud
from .sensing.measure import FusionConfig, Fused, Measurement, fuse, init_fused, measure

from .edges import (EdgeParams, EdgeSplitParams, EdgeState, FollowParams, PadEdges, canny, follow_edges,
                    follow_step, init_follow, pad_edges, press_aligned, sobel, split_at_corners)
from .edges.parts import (Part, PartDatabase, PartScanParams, assemble_part_database,
                          build_part_database, load_part_database, parts_from_scan, scan_object)
from .edges.congruence import (part_ambiguity, part_fit_matrix, part_fit_residual, part_surface_subsets,
                               tie_chance)
from .estimation.part_fitting import (PartFittingParams, PartHypotheses, PartMatches,
                                      best_hypothesis as best_part_hypothesis, check_part_placement,
                                      overlap_fraction, part_fitting, region_recognised, top_distinct_parts,
                                      top_matches)

from .estimation.part_recognition import (PartRecognitionParams, PartStepInfo, RegionSlots, init_slots,
                                          parts_step, segment_regions)

__version__ = "0.1.0"

enable_compilation_cache()          # on by default; TACTILE_JAX_COMPILE_CACHE=off turns it off

__all__ = [name for name in dir() if not name.startswith("_")]
