"""tactile-jax: haptic object recognition and 6-DoF localization in JAX.

The public API. Experiments and notebooks import only from here.

Database (§4.2):
    db = tactile_jax.load_database("paper45")      # built once, then cached
    db.summary()
Geometry kernels (jit, vmap-friendly, one point or one cloud at a time), in ``tj.geometry``:
    field_distance, field_inside, field_nearest, fpfh, estimate_normals, radius_neighbors, ray_cast, se3
Simulated sensing (§3, §4.1), one grasp at a time (vmap over grasps):
    gripper = tactile_jax.Gripper(); world = tactile_jax.true_geometry_from_database(db)
    m = tactile_jax.measure(key, gripper, world, tactile_jax.GROUND, obj, T_world_obj, T_cmd_eef)
    fused = tactile_jax.fuse(tactile_jax.init_fused(centre), m, gripper)
Exploration: random_pad_grasp, cone_pad_grasp (pad first, as the paper), steer_until_contact;
    random_wrist_pose, cone_wrist_pose (palm first).
Estimation: batch_ransac (§4.3.2) and best_hypothesis, bricppf_init / bricppf_step (Algorithm 1)
    with BRICPPFParams; ``tj.estimation``: log_likelihood (eq. 5-10), icp, kabsch, the part
    fitting of §5 and ``tj.estimation.reference``, the NumPy/SciPy reference of one step.
Runs: simulate_run(key, db, world, gripper, profile, obj, T_world_obj, RunConfig(...)), one whole
    exploration run (sensing, fusion, estimator per step) as one scan; vmap it over runs.
Experiments (§6): experiment_from_config (a composed hydra config -> ExperimentConfig),
    run_experiment (sharded over local devices, incremental, resumable), summarise,
    combine_summaries (one table over a sweep); from_dict / ConfigError for validated configs;
    ``tj.analysis``: descriptiveness (Fig. A1: Spin Image, PFH, FPFH over 19 shapes).
Recognition by parts (§5): simulate_parts_run(key, part_db, world, profile, obj, T_world_obj,
    PartsRunConfig(...)), one edge-following run with recognition by parts and the feedback of
    Fig. 10 (vmap over runs); load_part_database (built once, cached). ``tj.sensing``: tactile
    edge detection (canny, sobel, pad_edges) and split_at_corners; ``tj.exploration``: edge
    following and the part database's scan; ``tj.objects``: PartDatabase and its assembly;
    ``tj.analysis``: the congruence of parts (part_fit_matrix, part_ambiguity, tie_chance);
    ``tj.estimation``: part fitting (Algorithms 2-3, eq. 11-12) and parts_step.
Metrics (§6.1.3): pose_error (capped at 4 cm, only for the right object), pose_error_symmetric
    (ADD-S), pose_hit, rate_ci (Wilson), mean_ci (Student t), confusion_matrix,
    explored_at_first_match (recognition by parts).

Only the names in ``__all__`` are the top-level API; everything else is reached through its
stage's namespace (``tj.geometry``, ``tj.objects``, ``tj.sensing``, ``tj.exploration``,
``tj.estimation``, ``tj.analysis``, ``tj.metrics``, ``tj.config``, ``tj.files``).
"""

import jax as _jax

# Full float32 in every matmul. JAX's GPU default computes float32 dot products in TensorFloat32
# (10-bit mantissas: each product term rounded by up to 2^-11, about 0.3 mm for a coordinate
# 0.6 m out), and stage 3 of Batch RANSAC ranks features by a difference of large dot products
# (experiments/precision_check.py, experiments/results/precision.md). A precision the user has
# chosen (jax.config, or the JAX_DEFAULT_MATMUL_PRECISION variable) is left as it is. On a CPU
# this changes nothing.
if _jax.config.jax_default_matmul_precision is None:
    _jax.config.update("jax_default_matmul_precision", "highest")

from . import config, files, geometry, metrics, objects, sensing, exploration, estimation, analysis
from . import experiment, runs   # viz (matplotlib): import tactile_jax.viz
from .objects import (S_OBJ_MAX, SUBSETS, DatabaseParams, LoadOptions, MeshLoadError, ObjectDatabase,
                      ScannerConfig, build_database, load_database, load_mesh, make_object, make_subset,
                      object_names, partial_view)
from .sensing import (GROUND, PAD_324, PROFILES, UNDERWATER, Gripper, SensorProfile,
                      true_geometry_from_database)
from .sensing.measure import fuse, init_fused, measure
from .exploration import (cone_directions, cone_pad_grasp, cone_wrist_pose, random_pad_grasp,
                          random_wrist_pose, steer_until_contact)
from .estimation import (PAPER_CASES, BRICPPFParams, Hypotheses, Observation, ParticleState, RansacParams,
                         StepInfo, batch_ransac)
from .estimation import best as best_hypothesis
from .estimation import init as bricppf_init
from .estimation import step as bricppf_step
from .runs import PartsRunConfig, PartsRunResult, RunConfig, RunResult, simulate_parts_run, simulate_run
from .exploration import PartScanParams, load_part_database
from .metrics import (auroc, confusion_matrix, explored_at_first_match, mean_ci, pose_error, pose_error_symmetric,
                      pose_hit, rate_ci, threshold_at_rate)
from .config import ConfigError, from_dict, static_part, to_dict, traced
from .compile_cache import compilation_cache_dir, enable_compilation_cache
from .files import FolderBusy
from .experiment import (ExperimentConfig, OpenSetConfig, RecordError, Variant, combine_summaries,
                         experiment_from_config, load_experiment_database, read_records, run_experiment,
                         run_program_stats, summarise, true_poses)

__version__ = "0.1.0"

enable_compilation_cache()          # on by default; TACTILE_JAX_COMPILE_CACHE=off turns it off

__all__ = [
    # the database (§4.2)
    "load_database", "build_database", "load_mesh", "ObjectDatabase", "DatabaseParams", "ScannerConfig",
    "LoadOptions", "MeshLoadError", "object_names", "make_object", "make_subset", "partial_view",
    "SUBSETS", "S_OBJ_MAX",
    # the simulated hand, its sensing and exploration (§3, §4.1)
    "Gripper", "PAD_324", "SensorProfile", "GROUND", "UNDERWATER", "PROFILES",
    "true_geometry_from_database", "measure", "fuse", "init_fused",
    "random_pad_grasp", "cone_pad_grasp", "random_wrist_pose", "cone_wrist_pose", "cone_directions",
    "steer_until_contact",
    # the estimators (§4.3, Algorithm 1)
    "batch_ransac", "best_hypothesis", "bricppf_init", "bricppf_step", "BRICPPFParams", "RansacParams",
    "PAPER_CASES", "Observation", "ParticleState", "StepInfo", "Hypotheses",
    # whole runs (§6), and recognition by parts (§5)
    "simulate_run", "RunConfig", "RunResult", "simulate_parts_run", "PartsRunConfig", "PartsRunResult",
    "PartScanParams", "load_part_database",
    # experiments
    "experiment_from_config", "run_experiment", "ExperimentConfig", "Variant", "OpenSetConfig", "summarise",
    "combine_summaries", "read_records", "load_experiment_database", "true_poses", "run_program_stats",
    "RecordError", "FolderBusy",
    # configuration
    "ConfigError", "from_dict", "to_dict", "static_part", "traced",
    # metrics (§6.1.3)
    "pose_error", "pose_error_symmetric", "pose_hit", "rate_ci", "mean_ci", "confusion_matrix",
    "explored_at_first_match", "auroc", "threshold_at_rate",
    # the compilation cache
    "compilation_cache_dir", "enable_compilation_cache",
    # the pipeline's stages, as namespaces
    "geometry", "objects", "sensing", "exploration", "estimation", "analysis", "metrics", "config", "files",
    "experiment", "runs",
]
