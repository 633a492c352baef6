"""Experiments (§6): many exploration runs of one or more estimator variants, recorded and summarised.

An experiment explores each of some ``objects`` ``n_runs`` times at random true poses, with every
estimator *variant* (the paper's figures compare BRICPPF with Batch RANSAC, or Batch RANSAC's
cases a-d), for ``n_steps`` exploration steps, and reports per step:

* the recognition rate (top-1: the maximum-weight hypothesis is the true object) with its 95 %
  Wilson interval;
* the pose error of §6.1.3 (mean distance of the database cloud at the true and at the estimated
  pose, only where the object is right, capped at 4 cm) with its 95 % Student-t interval, and the
  symmetry-aware ADD-S;
* the computation time per run-step (a chunk's wall time over its runs × steps; the first chunk
  of each variant, which includes compilation, is reported apart).

Runs are independent: run ``r`` of object ``o`` has the key ``fold_in(fold_in(key(seed), o), r)``
and the true pose drawn from the same numbers, so every variant sees the same poses and, with the
same exploration, the same grasps; and a run's result does not depend on its chunk or device.
Chunks of runs are vmapped and sharded over all local devices along a ``runs`` mesh axis
(:func:`jax.sharding.NamedSharding`); a chunk is padded to a multiple of the device count.

Output directory (everything is written incrementally; a killed experiment resumes from it):

* ``experiment.json`` — the configuration; a rerun into the same directory with another
  configuration is refused;
* ``records/<variant>__<object>__<first run>.csv`` and ``.npz`` — one tidy table (one row per run
  and step) and the raw arrays of every finished chunk, each written atomically;
* ``runs.csv`` — all records together; ``summary.json``, ``summary.md`` (with the paper's reported
  numbers next to ours) and ``figure.png`` / ``figure.pdf``, from :func:`summarise`.

The package's modules: :mod:`.config` (validation of a composed config), :mod:`.runner` (compiled
programs, chunks, devices), :mod:`.records` (the folder's files, checked on read),
:mod:`.summary` (tables and figures) and :mod:`.sweeps` (hydra multirun callbacks).
"""

from .config import (PAD_CHOICES, UNKNOWN_FIT_MM, ExperimentConfig, OpenSetConfig, Variant, estimator_run_config, experiment_from_config,
                     fit_exploration_radius, largest_extent, load_experiment_database, sensor_fields)
from .records import RECORD_COLUMNS, RecordError, read_chunk, read_records
from .runner import run_experiment, run_program_stats, true_poses
from .summary import combine_summaries, summarise
from .sweeps import sweep_errors

try:  # hydra callbacks (conf/config.yaml names them as tactile_jax.experiment.SweepCheck / SweepTable)
    from .sweeps import SweepCheck, SweepTable
except ImportError:  # pragma: no cover - hydra did not import; the rest works without it
    pass
