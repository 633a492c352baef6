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
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from .config import ConfigError, check_number, from_dict, static_part, to_dict, traced
from .estimation.batch_ransac import PAPER_CASES
from .estimation.bricppf import BRICPPFParams
from .files import FolderBusy, folder_lock, write_atomic, write_json_atomic, write_text_atomic
from .objects.database import DatabaseParams
from .objects.meshio import LoadOptions
from .metrics import ADDS_QUERY_POINTS, POSE_ERROR_CAP, pose_error, pose_error_symmetric, mean_ci, rate_ci
from .estimation.registry import BUILT_IN
from .runs import PartsRunConfig, RunConfig, simulate_parts_run, simulate_run
from .sensing.measure import FusionConfig

PAD_CHOICES = (72, 324)
RECORD_COLUMNS = ("variant", "object", "run", "step", "answer", "correct", "pose_error_mm",
                  "adds_mm", "cloud_size", "contact", "sec_per_run_step", "includes_compile",
                  "part_top5", "explored")


@dataclass(frozen=True)
class Variant:
    """One estimator setting of an experiment: a label for tables and plots, and the run config."""

    label: str
    run: "RunConfig | PartsRunConfig"


@dataclass(frozen=True)
class ExperimentConfig:
    """A whole experiment (hashable, static). See the module docstring.

    name: the experiment (``fig14``); title: the figure's title. db: a catalog subset
    (``paper45``, ``paper5``, ``edges20``) unless ``db_folder`` names a folder of meshes.
    profile: ``ground`` or ``underwater``; pads: 72 or 324 sensels; sensor: ``(field, value)``
    pairs that replace real values of that profile (``sensor.sigma_sensel=0.01``: σ_sensel of eq. 2,
    ``sensor.eef_sigma_pos``, ``sensor.gain``, ... any real field of :class:`SensorProfile`). They
    are traced, so a sweep over them runs on one compiled program. objects: the explored objects.
    n_runs: runs per object and variant; chunk: runs vmapped at once (per device count);
    pose_offset: the true pose's translation, uniform in ± this (m), its rotation uniform.
    paper: the paper's reported results, one line each, for ``summary.md``.
    """

    name: str
    objects: tuple[str, ...]
    variants: tuple[Variant, ...]
    db: str = "paper45"
    db_folder: str | None = None
    profile: str = "ground"
    pads: int = 72
    sensor: tuple[tuple[str, float], ...] = ()
    n_runs: int = 20
    chunk: int = 20
    seed: int = 0
    pose_offset: float = 0.05
    title: str = ""
    paper: tuple[str, ...] = ()
    db_params: DatabaseParams = field(default_factory=DatabaseParams)
    db_load: LoadOptions = field(default_factory=LoadOptions)
    db_skip_bad: bool = False
    parts_scan: "PartScanParams | None" = None

    @property
    def by_parts(self) -> bool:
        """Recognition by parts (§5): edge following with the 324-sensel pad, a part database."""
        return any(isinstance(v.run, PartsRunConfig) for v in self.variants)

    def __post_init__(self):
        from .sensing import PROFILES
        if not self.objects:
            raise ConfigError("experiment.objects: no object to explore")
        if not self.variants:
            raise ConfigError("experiment.variants: no estimator variant")
        labels = [v.label for v in self.variants]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"experiment.variants: labels must differ, got {labels}")
        if self.profile not in PROFILES:
            raise ConfigError(f"sensor.profile: {self.profile!r} is not one of {sorted(PROFILES)}")
        if self.pads not in PAD_CHOICES:
            raise ConfigError(f"sensor.pads: {self.pads} is not one of {PAD_CHOICES}")
        real = sensor_fields()
        for k, v in self.sensor:
            if k not in real:
                raise ConfigError(f"sensor.{k}: unknown key; known: {sorted(('pads', 'profile') + real)}")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"sensor.{k}: expected a finite number ≥ 0, got {v!r}")
        try:
            self.sensor_profile()                     # SensorProfile checks the values themselves
        except ValueError as e:
            raise ConfigError(str(e)) from None
        try:
            check_number("experiment.pose_offset", self.pose_offset, lo=0,
                         why="the true pose's translation range in metres")
        except ValueError as e:
            raise ConfigError(str(e)) from None
        if self.n_runs < 1 or self.chunk < 1:
            raise ConfigError(f"experiment.n_runs and experiment.chunk must be ≥ 1, got {self.n_runs}, {self.chunk}")
        if len({v.run.n_steps for v in self.variants}) != 1:
            raise ConfigError("experiment.variants: all variants must run the same number of steps")
        if self.by_parts:
            if not all(isinstance(v.run, PartsRunConfig) for v in self.variants):
                raise ConfigError("experiment.variants: recognition by parts cannot be mixed with "
                                  "grasp-based estimators in one experiment")
            if self.pads != 324:
                raise ConfigError(f"sensor.pads: edge following needs the 324-sensel pad (sensor=highres), "
                                  f"got {self.pads}")

    @property
    def n_steps(self) -> int:
        return self.variants[0].run.n_steps

    def sensor_profile(self):
        """The :class:`SensorProfile` the runs use: ``profile`` with the ``sensor`` overrides."""
        from .sensing import PROFILES
        return dataclasses.replace(PROFILES[self.profile], **{k: float(v) for k, v in self.sensor})


def sensor_fields() -> tuple[str, ...]:
    """The real-valued fields of :class:`SensorProfile` an experiment may override (``sensor.*``)."""
    from .sensing import SensorProfile
    return tuple(f.name for f in dataclasses.fields(SensorProfile) if f.type in (float, "float"))


# --------------------------------------------------------------------------- configuration

def estimator_run_config(est: Mapping, n_steps: int, strategy: str, tries: int,
                         fusion: Mapping | None = None, where: str = "estimator",
                         follow: Mapping | None = None, scan: "PartScanParams | None" = None):
    """A :class:`RunConfig` from an ``estimator`` group: ``name`` (bricppf or batch_ransac), an
    optional Batch RANSAC ``case`` (a-d, Fig. 13: sets N and R) and any :class:`BRICPPFParams`
    field (``ransac`` nested). Batch RANSAC alone uses the ``ransac`` fields."""
    est = dict(est or {})
    name = est.pop("name", "bricppf")
    if (name == "parts") != (strategy == "edges"):
        raise ConfigError(f"{where}.name: {name!r} with exploration.strategy {strategy!r}: recognition "
                          "by parts goes with edge following (estimator=parts exploration=edges), and only with it")
    if name == "parts":
        from .edges.follow import FollowParams
        from .edges.parts import PartScanParams
        from .estimation.part_recognition import PartRecognitionParams
        fp = from_dict(FollowParams, follow or {}, "exploration.follow")
        sp = dataclasses.replace(scan or PartScanParams(), follow=fp)
        try:
            return PartsRunConfig(n_steps=n_steps, follow=fp, scan=sp,
                                  recognition=from_dict(PartRecognitionParams, est, where))
        except ConfigError:
            raise
        except ValueError as e:
            raise ConfigError(str(e)) from None
    case = est.pop("case", None)
    if case is not None:
        if case not in PAPER_CASES:
            raise ConfigError(f"{where}.case: {case!r} is not one of {sorted(PAPER_CASES)}")
        n, r = PAPER_CASES[case]
        est["ransac"] = {**(est.get("ransac") or {}), "n_triplets": n, "n_registrations": r}
    params = from_dict(BRICPPFParams, est, where)
    try:
        return RunConfig(n_steps=n_steps, strategy=strategy, tries=tries, estimator=name,
                         fusion=from_dict(FusionConfig, fusion, "fusion"), bricppf=params)
    except ConfigError:
        raise
    except ValueError as e:
        raise ConfigError(str(e)) from None


def experiment_from_config(cfg: Mapping) -> ExperimentConfig:
    """The frozen :class:`ExperimentConfig` of a composed hydra config (as plain containers).

    Expected groups: ``db`` (``objects`` or ``folder``), ``sensor`` (``profile``, ``pads``),
    ``exploration`` (``strategy``, ``tries``), ``estimator`` and ``experiment`` (``name``,
    ``objects``, ``n_runs``, ``n_steps``, ``chunk``, optional ``variants``: a list of
    ``{label, estimator}``, ``paper``), plus ``seed``. (The ``scale`` group of ``conf/`` sets
    ``experiment.n_runs`` etc. before this sees them.)
    """
    cfg = dict(cfg)
    known = {"db", "sensor", "exploration", "estimator", "experiment", "fusion", "seed", "hydra"}
    for k in cfg:
        if k not in known:
            raise ConfigError(f"{k}: unknown top-level key; known: {sorted(known)}")
    exp = dict(cfg.get("experiment") or {})
    allowed = {"name", "title", "objects", "n_runs", "n_steps", "chunk", "pose_offset", "variants", "paper"}
    for k in exp:
        if k not in allowed:
            raise ConfigError(f"experiment.{k}: unknown key; known: {sorted(allowed)}")
    sensor = dict(cfg.get("sensor") or {})      # keys besides profile and pads: checked by ExperimentConfig
    explo = dict(cfg.get("exploration") or {})
    for k in explo:
        if k not in ("strategy", "tries", "follow"):
            raise ConfigError(f"exploration.{k}: unknown key; known: ['follow', 'strategy', 'tries']")
    if explo.get("follow") and explo.get("strategy") != "edges":
        raise ConfigError("exploration.follow: edge-following settings need exploration.strategy: edges")
    db = dict(cfg.get("db") or {})
    for k in db:
        if k not in ("objects", "folder", "params", "scale", "max_extent", "max_size", "center", "skip_bad", "parts"):
            raise ConfigError(f"db.{k}: unknown key; known: ['center', 'folder', 'max_extent', 'max_size', "
                              "'objects', 'params', 'parts', 'scale', 'skip_bad']")
    if db.get("folder") == "???":           # hydra's mark of a value nobody gave (conf/db/folder.yaml)
        raise ConfigError("db.folder: db=folder needs the folder of meshes: add db.folder=/path/to/meshes")
    if not db.get("objects") and not db.get("folder"):
        raise ConfigError("db: set db.objects (a catalog subset) or db.folder (a folder of meshes)")
    try:
        db_params = DatabaseParams.from_dict(db.get("params") or {}, "db.params")
    except ValueError as e:
        raise ConfigError(str(e)) from None
    db_load = from_dict(LoadOptions, {k: db[k] for k in ("scale", "max_extent", "max_size", "center") if k in db}, "db")
    n_steps = exp.get("n_steps", 40)
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise ConfigError(f"experiment.n_steps: expected an integer ≥ 1, got {n_steps!r}")
    strategy, tries = explo.get("strategy", "random"), explo.get("tries", 3)
    from .edges.parts import PartScanParams
    scan = from_dict(PartScanParams, db.get("parts") or {}, "db.parts")
    fusion = cfg.get("fusion")
    variants = exp.get("variants")
    if variants:
        vs = []
        for i, v in enumerate(variants):
            v = dict(v)
            for k in v:
                if k not in ("label", "estimator"):
                    raise ConfigError(f"experiment.variants[{i}].{k}: unknown key; known: ['estimator', 'label']")
            est = v.get("estimator") or {}
            label = v.get("label") or est.get("name", "bricppf")
            vs.append(Variant(str(label), estimator_run_config(est, n_steps, strategy, tries, fusion,
                                                               f"experiment.variants[{i}].estimator",
                                                               explo.get("follow"), scan)))
    else:
        est = dict(cfg.get("estimator") or {})
        label = est.get("name", "bricppf") + (f" case {est['case']}" if est.get("case") else "")
        vs = [Variant(label, estimator_run_config(est, n_steps, strategy, tries, fusion,
                                                  follow=explo.get("follow"), scan=scan))]
    objects = exp.get("objects") or ()
    if isinstance(objects, str):
        objects = objects.split(",")
    kw = dict(name=str(exp.get("name", "experiment")), objects=tuple(objects), variants=tuple(vs),
              db=db.get("objects") or "folder", db_folder=db.get("folder"),
              profile=sensor.get("profile", "ground"), pads=sensor.get("pads", 72),
              sensor=tuple(sorted((k, v) for k, v in sensor.items() if k not in ("profile", "pads"))),
              n_runs=exp.get("n_runs", 20), chunk=exp.get("chunk", 20), seed=cfg.get("seed", 0),
              pose_offset=exp.get("pose_offset", 0.05), title=exp.get("title", ""),
              paper=tuple(exp.get("paper") or ()), db_params=db_params, db_load=db_load,
              db_skip_bad=bool(db.get("skip_bad", False)),
              parts_scan=scan if strategy == "edges" else None)
    for k in ("n_runs", "chunk", "seed", "pads"):
        if isinstance(kw[k], bool) or not isinstance(kw[k], int):
            raise ConfigError(f"{k}: expected an integer, got {kw[k]!r}")
    if not kw["db_folder"]:
        from .objects.catalog import object_names
        try:
            names = object_names(kw["db"])
        except (KeyError, ValueError) as e:
            raise ConfigError(f"db.objects: {e}") from None
        for n in kw["objects"]:
            if n not in names:
                raise ConfigError(f"experiment.objects: {n!r} is not in the {kw['db']!r} database")
    return ExperimentConfig(**kw)


def load_experiment_database(exp: ExperimentConfig, progress: bool = True):
    """The database an experiment matches against (built once, then cached)."""
    from .objects.database import load_database
    if exp.db_folder:
        return load_database(folder=exp.db_folder, params=exp.db_params, load_options=exp.db_load,
                             skip_bad=exp.db_skip_bad, progress=progress)
    return load_database(exp.db, params=exp.db_params, progress=progress)


# --------------------------------------------------------------------------- running

def true_poses(seed: int, obj: int, n_runs: int, offset: float) -> np.ndarray:
    """(n_runs, 4, 4) float32 true T_world_obj of an object's runs: uniform rotations, translations
    uniform in ± ``offset``. Run r's pose depends only on (seed, obj, r)."""
    from scipy.spatial.transform import Rotation
    T = np.tile(np.eye(4), (n_runs, 1, 1))
    for r in range(n_runs):
        rng = np.random.default_rng([seed, obj, r])
        T[r, :3, :3] = Rotation.random(random_state=rng).as_matrix()
        T[r, :3, 3] = rng.uniform(-offset, offset, 3)
    return T.astype(np.float32)


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in s)


def _manifest(exp: ExperimentConfig) -> dict:
    d = to_dict(exp)
    if not d.get("sensor"):
        d.pop("sensor", None)          # as written before sensor overrides existed: those resume
    for k in ("min_size", "max_size"):  # likewise for the size limits of user meshes, at their defaults
        if d.get("db_load", {}).get(k) == getattr(LoadOptions, k):
            d["db_load"].pop(k)
    return {"format": 1, "experiment": d}


class RecordError(RuntimeError):
    """A damaged file of an experiment directory; the message names it and says what to do."""


def _read_manifest(path: Path) -> dict:
    """experiment.json, checked: a damaged one is a RecordError naming it (not a raw traceback)."""
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        d["experiment"]["variants"][0]["run"]["n_steps"]
        return d
    except (UnicodeDecodeError, json.JSONDecodeError, KeyError, IndexError, TypeError) as e:
        raise RecordError(f"{path}: damaged ({type(e).__name__}: {e}); it records the configuration "
                          "of this folder's results: restore it, or use another output directory "
                          "(hydra.run.dir=...)") from None


def _check_out_dir(out: Path, exp: ExperimentConfig) -> None:
    """Claim ``out`` for ``exp``, or refuse it when it holds results of another configuration. A
    folder whose experiment.json names another configuration but that holds no finished chunk
    (a run that failed before its first one) is claimed anew: there is nothing to protect."""
    path = out / "experiment.json"
    want = _manifest(exp)
    if path.exists() and any((out / "records").glob("*.csv")):
        have, b = _read_manifest(path), json.loads(json.dumps(want))
        if have != b:
            a, b = have.get("experiment", {}), b["experiment"]
            diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            raise ConfigError(f"{out}: holds results of another configuration (differs in {diff}); "
                              "use another output directory (hydra.run.dir=...)")
        return
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, want)


_RUNNERS: dict = {}
_TRACES = [0]


def run_program_stats() -> dict:
    """``{"programs": distinct whole-run programs this process holds, "traces": how often they
    were traced, "loaded": how many were read back traced from the exported-program cache}``. A
    program is traced (or read back) once per static shape, so ``traces + loaded == programs``
    unless something forced a retrace, and a sweep over real-valued parameters, seeds or sensor
    profiles adds at most one program."""
    loaded = sum(getattr(f, "loaded", 0) for f in _RUNNERS.values())
    return {"programs": len(_RUNNERS), "traces": _TRACES[0], "loaded": loaded}


def _runner(db, world, gripper, profile, cfg, seed: int, mesh, part_db=None):
    """jit(vmap(simulate_run)) over a chunk, with the chunk sharded along the mesh's runs axis.

    Only shapes and loop counts are static: the run configuration's and the sensor profile's real
    values (λ, σ, d_outlier, gains, noise, EEF error, which pads report, ...) and the seed's key are
    traced arguments, and so are the database and the geometry. One compiled program therefore
    serves both sensor profiles, every seed and every value of a real-valued parameter at the same
    shapes; programs are kept per (static part of the run config, pad, devices, part count) for the
    life of the process, and compiled ones also persist on disk (:func:`enable_compilation_cache`).
    On one device the traced program persists too (:class:`~tactile_jax.compile_cache.ExportedProgram`),
    so a second process neither traces nor compiles it; a program sharded over several devices is
    traced in every process (an exported program fixes its device assignment).
    """
    from jax.sharding import NamedSharding, PartitionSpec as P
    from .compile_cache import ExportedProgram
    parts = isinstance(cfg, PartsRunConfig)
    static = (static_part(cfg), static_part(profile), gripper.pad, parts and part_db.n_parts)
    cache_key = static + (tuple(mesh.devices.flat),)
    if cache_key not in _RUNNERS:
        def one(db_, world_, pdb_, cfg_, profile_, base_data, obj, run, T_true):
            base = jax.random.wrap_key_data(base_data)    # key data: an exported program takes no typed key
            key = jax.random.fold_in(jax.random.fold_in(base, obj), run)
            if parts:
                r = simulate_parts_run(key, pdb_, world_, profile_, obj, T_true, cfg_)
            else:
                r = simulate_run(key, db_, world_, gripper, profile_, obj, T_true, cfg_)
            err, ok = jax.vmap(lambda o, T: pose_error(db_, obj, T_true, o, T))(r.obj, r.T_world_obj)
            adds, _ = jax.vmap(lambda o, T: pose_error_symmetric(db_, obj, T_true, o, T,
                                                                 n_query=ADDS_QUERY_POINTS))(r.obj, r.T_world_obj)
            return r, err, adds, ok

        batched = jax.vmap(one, in_axes=(None,) * 6 + (0, 0, 0))

        def counted(*a):
            _TRACES[0] += 1                      # Python runs here once per trace
            return batched(*a)

        # an estimator registered from outside the package is not in the package's hash: its
        # program is traced in every process instead of being read back stale
        built_in = isinstance(cfg, PartsRunConfig) or cfg.estimator in BUILT_IN
        if mesh.devices.size == 1 and built_in:
            _RUNNERS[cache_key] = ExportedProgram("run", counted, static)
        else:
            _RUNNERS[cache_key] = jax.jit(counted, out_shardings=NamedSharding(mesh, P("runs")))
    f = _RUNNERS[cache_key]
    runs_axis, replicated = NamedSharding(mesh, P("runs")), NamedSharding(mesh, P())
    db_r, world_r = jax.device_put(db, replicated), jax.device_put(world, replicated)
    pdb_r = jax.device_put(part_db, replicated) if parts else None
    cfg_r, prof_r = jax.device_put(traced(cfg), replicated), jax.device_put(traced(profile), replicated)
    base = jax.device_put(jax.random.key_data(jax.random.key(seed)), replicated)

    def call(obj: np.ndarray, run: np.ndarray, T: np.ndarray):
        return f(db_r, world_r, pdb_r, cfg_r, prof_r, base,
                 *[jax.device_put(jnp.asarray(a), runs_axis) for a in (obj, run, T)])

    return call


def largest_extent(db) -> float:
    """The longest bounding-box side (m) over the database's objects (their fine clouds)."""
    pts, mask = np.asarray(db.fine_points), np.asarray(db.fine_mask)
    return max(float(np.ptp(p[m], axis=0).max()) for p, m in zip(pts, mask) if m.any())


def fit_exploration_radius(db, runs: list, parts_scan=None) -> tuple[list, Any]:
    """The run configurations with s_obj_max (§4.1.2: the cone strategy's start radius, the
    free-space box of eq. 4, the part scan's jumps) raised to the database's largest object where
    that is larger, with a warning saying so; unchanged otherwise (every catalog object is under
    the paper's 0.20 m). s_obj_max is traced, so this compiles nothing new."""
    L = largest_extent(db)
    have = max([r.s_obj_max if isinstance(r, RunConfig) else r.scan.s_obj_max for r in runs]
               + ([parts_scan.s_obj_max] if parts_scan is not None else []))
    if L <= have:
        return runs, parts_scan
    import warnings
    warnings.warn(f"the database's largest object is {L:.3f} m, over s_obj_max = {have:.3f} m: exploring "
                  f"with s_obj_max = {L:.3f} m (cone start radius, free-space box, part-scan jumps)", stacklevel=3)
    out = [dataclasses.replace(r, s_obj_max=L) if isinstance(r, RunConfig)
           else dataclasses.replace(r, scan=dataclasses.replace(r.scan, s_obj_max=L)) for r in runs]
    return out, (dataclasses.replace(parts_scan, s_obj_max=L) if parts_scan is not None else None)


def run_experiment(exp: ExperimentConfig, out_dir: str | os.PathLike, db=None, progress: bool = True,
                   devices=None, max_chunks: int | None = None, plot: bool = True) -> Path:
    """Run (or resume) an experiment into ``out_dir``; returns the directory.

    Runs already recorded in ``out_dir/records`` are skipped, so a killed experiment restarts
    where it stopped; nothing finished is redone. ``db``: the database, if already loaded (it must
    be the experiment's). ``devices``: the devices to shard runs over (default: all local
    devices). ``max_chunks``: stop after computing this many chunks (a time-boxed session; the
    next call goes on). Ends with :func:`summarise` (``plot=False``: tables only, no figure).

    One process at a time works in ``out_dir``: a second one raises :class:`FolderBusy` at once,
    naming the first one's pid.
    """
    out = Path(out_dir)
    # one process per folder: a second one is refused at once instead of redoing the same work
    with folder_lock(out, f"experiment {exp.name!r}"):
        return _run_experiment(exp, out, db, progress, devices, max_chunks, plot)


def _run_experiment(exp, out, db, progress, devices, max_chunks, plot) -> Path:
    from jax.sharding import Mesh
    from .sensing import PROFILES, Gripper, PAD_72, PAD_324, true_geometry_from_database

    _check_out_dir(out, exp)
    rec_dir = out / "records"
    rec_dir.mkdir(exist_ok=True)
    db = db if db is not None else load_experiment_database(exp, progress=progress)
    for n in exp.objects:
        if n not in db.names:
            raise ConfigError(f"experiment.objects: {n!r} is not in the database {exp.db!r} "
                              f"(it has {', '.join(db.names[:8])}{', ...' if db.n_objects > 8 else ''})")
    world = true_geometry_from_database(db)
    gripper = Gripper(PAD_324 if exp.pads == 324 else PAD_72)
    profile = exp.sensor_profile()
    run_cfgs, parts_scan = fit_exploration_radius(db, [v.run for v in exp.variants], exp.parts_scan)
    part_db = None
    if exp.by_parts:
        from .edges.parts import load_part_database
        part_db, report = load_part_database(db, world, profile, parts_scan, exp.seed, progress=progress)
        write_json_atomic(out / "part_database.json", report)
    devs = list(devices) if devices is not None else jax.local_devices()
    mesh = Mesh(np.array(devs), ("runs",))
    n_dev = len(devs)
    chunk = -(-min(exp.chunk, exp.n_runs) // n_dev) * n_dev          # a multiple of the devices

    rows_done, damaged = _read_setting_aside_damaged(out, exp.n_steps)
    for msg in damaged:
        import warnings
        warnings.warn(msg, stacklevel=2)
    done = {(r["variant"], r["object"], int(r["run"])) for r in rows_done}
    todo = []        # chunks of the runs not yet recorded (whatever chunking wrote the others)
    for vi, v in enumerate(exp.variants):
        for name in exp.objects:
            left = [r for r in range(exp.n_runs) if (v.label, name, r) not in done]
            for i in range(0, len(left), chunk):
                todo.append((vi, name, np.asarray(left[i:i + chunk])))
    total = len(exp.variants) * len(exp.objects) * exp.n_runs
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=total, initial=total - sum(len(t[2]) for t in todo), unit="run",
                   desc=exp.name, dynamic_ncols=True)
    runners: dict[int, Any] = {}
    compiled: set = set()
    if max_chunks is not None:
        todo = todo[:max_chunks]
    for vi, name, runs in todo:
        v = exp.variants[vi]
        o = db.index(name)
        if vi not in runners:
            runners[vi] = _runner(db, world, gripper, profile, run_cfgs[vi], exp.seed, mesh, part_db)
        first = vi not in compiled                # this call may compile (or reuse a runner)
        compiled.add(vi)
        n = len(runs)
        stem = f"{_slug(v.label)}__{_slug(name)}__{runs[0]:05d}-{runs[-1]:05d}"
        pad = np.concatenate([runs, np.full(chunk - n, runs[-1])])   # one compiled chunk size
        T_true = true_poses(exp.seed, o, exp.n_runs, exp.pose_offset)[pad]
        if bar is not None:
            bar.set_postfix_str(f"{v.label} · {name} · runs {runs[0]}-{runs[-1]}"
                                + (" (compiling)" if first else ""))
        t0 = time.perf_counter()
        r, err, adds, ok = runners[vi](np.full(chunk, o, np.int32), pad.astype(np.int32), T_true)
        r, err, adds, ok = jax.tree.map(lambda a: np.asarray(a)[:n], (r, err, adds, ok))
        dt = time.perf_counter() - t0
        per = dt / (n * exp.n_steps)
        rows = []
        for i, run in enumerate(runs):
            for s in range(exp.n_steps):
                ans = int(r.obj[i, s])
                rows.append([v.label, name, int(run), s + 1, db.names[ans] if ans >= 0 else "",
                             int(ans == o), f"{err[i, s] * 1e3:.4f}" if ok[i, s] else "",
                             f"{adds[i, s] * 1e3:.4f}" if ok[i, s] else "", int(r.cloud_size[i, s]),
                             int(r.contact[i, s]), f"{per:.6g}", int(first),
                             int(r.part_top5[i, s]) if exp.by_parts else "",
                             f"{r.explored[i, s]:.4f}" if exp.by_parts else ""])

        def write_csv(f):
            w = csv.writer(f)
            w.writerow(RECORD_COLUMNS)
            w.writerows(rows)

        write_atomic(rec_dir / f"{stem}.npz", lambda f: np.savez_compressed(
            f, runs=runs, obj_true=np.full(n, o), T_true=T_true[:n], obj=r.obj,
            T_world_obj=r.T_world_obj, score=r.score, contact=r.contact, cloud_size=r.cloud_size,
            pose_error=err, adds=adds, valid=ok, seconds=dt,
            **({"part_top5": r.part_top5, "part_top5_placed": r.part_top5_placed, "explored": r.explored}
               if exp.by_parts else {})))
        write_atomic(rec_dir / f"{stem}.csv", write_csv, mode="w")   # the csv marks the chunk done
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()
    summarise(out, plot=plot)
    return out


# --------------------------------------------------------------------------- summaries

def read_chunk(csv_path: str | os.PathLike, n_steps: int | None = None) -> list[dict]:
    """The rows of one finished chunk (``records/<stem>.csv``), checked against its arrays
    (``<stem>.npz``): UTF-8 text with the header ``RECORD_COLUMNS``, every row complete, the
    runs of the two files the same, and each run's steps 1..n_steps once each; the npz must load
    in full (zip's CRC catches damaged bytes). Anything else is a :class:`RecordError` naming the
    file."""
    p = Path(csv_path)
    npz = p.with_suffix(".npz")
    try:
        with open(p, encoding="utf-8", newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            header = tuple(reader.fieldnames or ())
    except UnicodeDecodeError as e:
        raise RecordError(f"{p}: damaged: not a records file (not UTF-8 text: {e.reason})") from None
    except csv.Error as e:
        raise RecordError(f"{p}: damaged: {e}") from None
    if header != RECORD_COLUMNS:
        raise RecordError(f"{p}: damaged: its header is not the records' columns")
    for i, r in enumerate(rows):
        if None in r or any(v is None for v in r.values()):
            raise RecordError(f"{p}: damaged: row {i + 2} has {len(r) - (None in r)} fields, not "
                              f"{len(RECORD_COLUMNS)} (a cut or overwritten file)")
    try:
        with np.load(npz) as z:
            arrays = {k: z[k] for k in z.files}
        runs = {int(x) for x in arrays["runs"]}
    except FileNotFoundError:
        raise RecordError(f"{p}: its arrays {npz.name} are missing") from None
    except Exception as e:                    # zipfile.BadZipFile, a CRC error, a missing key, ...
        raise RecordError(f"{npz}: damaged ({type(e).__name__}: {e})") from None
    try:
        steps: dict[int, list[int]] = {}
        for r in rows:
            steps.setdefault(int(r["run"]), []).append(int(r["step"]))
    except ValueError as e:
        raise RecordError(f"{p}: damaged: {e}") from None
    if set(steps) != runs:
        raise RecordError(f"{p}: damaged: its runs {sorted(steps)} are not those of {npz.name} {sorted(runs)}")
    want = list(range(1, (n_steps or max(max(s) for s in steps.values())) + 1)) if steps else []
    bad = [r for r, s in steps.items() if sorted(s) != want]
    if bad:
        raise RecordError(f"{p}: damaged: run {bad[0]} does not have steps 1-{len(want)} once each")
    return rows


def _n_steps(out: Path) -> int | None:
    path = out / "experiment.json"
    return _read_manifest(path)["experiment"]["variants"][0]["run"]["n_steps"] if path.exists() else None


def read_records(out_dir: str | os.PathLike) -> list[dict]:
    """All finished records of an experiment directory (rows of ``RECORD_COLUMNS``), each chunk
    checked by :func:`read_chunk`: a damaged one is a :class:`RecordError` naming it
    (``run_experiment`` moves damaged chunks aside and computes them again)."""
    out = Path(out_dir)
    n_steps = _n_steps(out)
    rows = []
    for p in sorted((out / "records").glob("*.csv")):
        rows.extend(read_chunk(p, n_steps))
    return rows


def _read_setting_aside_damaged(out: Path, n_steps: int) -> tuple[list[dict], list[str]]:
    """The rows of every sound chunk, as :func:`read_records`, in one pass; every damaged chunk
    (csv and npz) is moved to ``records/damaged/`` instead, so that its runs are computed again
    and nothing is deleted. Returns the rows and the messages, one per damaged chunk."""
    rows, said = [], []
    for p in sorted((out / "records").glob("*.csv")):
        try:
            rows.extend(read_chunk(p, n_steps))
        except RecordError as e:
            aside = out / "records" / "damaged"
            aside.mkdir(exist_ok=True)
            stamp = time.strftime("%Y%m%dT%H%M%S")
            for q in (p, p.with_suffix(".npz")):
                if q.exists():
                    os.replace(q, aside / f"{q.name}.{stamp}")
            said.append(f"{e}; moved to {aside.relative_to(out)}/, its runs are computed again")
    return rows, said


def _steps_shown(n_steps: int) -> list[int]:
    return sorted({s for s in (1, 3, 5, 10, 15, 20, 30, 40, n_steps) if s <= n_steps})


def summarise(out_dir: str | os.PathLike, plot: bool = True) -> dict:
    """Write ``runs.csv``, ``summary.json``, ``summary.md`` and the figure of an experiment
    directory from its finished records; returns the summary."""
    out = Path(out_dir)
    exp = _read_manifest(out / "experiment.json")["experiment"]
    rows = read_records(out)                   # every chunk read and checked before anything is written
    def write_runs(f):
        w = csv.DictWriter(f, RECORD_COLUMNS)
        w.writeheader()
        w.writerows(rows)

    write_atomic(out / "runs.csv", write_runs, mode="w")
    n_steps = exp["variants"][0]["run"]["n_steps"]
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["variant"], r["object"]), []).append(r)
    summary = {"name": exp["name"], "title": exp.get("title", ""), "n_steps": n_steps,
               "profile": exp["profile"], "db": exp["db_folder"] or exp["db"], "groups": []}
    for v in [v["label"] for v in exp["variants"]]:
        for name in exp["objects"] + ["all"]:
            sel = [r for r in rows if r["variant"] == v and (name == "all" or r["object"] == name)]
            if not sel or (name == "all" and len(exp["objects"]) == 1):
                continue
            keys = sorted({(r["object"], int(r["run"])) for r in sel})
            idx = {k: i for i, k in enumerate(keys)}
            hit = np.zeros((len(keys), n_steps), bool)
            err = np.zeros((len(keys), n_steps))
            adds = np.zeros((len(keys), n_steps))
            ok = np.zeros((len(keys), n_steps), bool)
            sec, sec_compile = [], []
            for r in sel:
                i, s = idx[(r["object"], int(r["run"]))], int(r["step"]) - 1
                hit[i, s] = r["correct"] == "1"
                if r["pose_error_mm"]:
                    ok[i, s] = True
                    err[i, s], adds[i, s] = float(r["pose_error_mm"]), float(r["adds_mm"])
                (sec_compile if r["includes_compile"] == "1" else sec).append(float(r["sec_per_run_step"]))
            cap_mm = (0.0, 1000 * POSE_ERROR_CAP)
            rate = rate_ci(hit, axis=0)
            pe, pa = mean_ci(err, ok, axis=0, bounds=cap_mm), mean_ci(adds, ok, axis=0, bounds=cap_mm)
            part = {}
            if sel[0].get("part_top5", "") != "":
                top5 = np.zeros((len(keys), n_steps), bool)
                expl = np.zeros((len(keys), n_steps))
                for r in sel:
                    i, s_ = idx[(r["object"], int(r["run"]))], int(r["step"]) - 1
                    top5[i, s_], expl[i, s_] = r["part_top5"] == "1", float(r["explored"])
                pr, ex = rate_ci(top5, axis=0), mean_ci(expl, np.ones_like(top5), axis=0, bounds=(0.0, 1.0))
                part = {"part_rate": pr.value.tolist(), "part_rate_lo": pr.lo.tolist(),
                        "part_rate_hi": pr.hi.tolist(), "explored": ex.value.tolist(),
                        "explored_lo": ex.lo.tolist(), "explored_hi": ex.hi.tolist()}
            summary["groups"].append({
                "variant": v, "object": name, "runs": len(keys),
                "rate": rate.value.tolist(), "rate_lo": rate.lo.tolist(), "rate_hi": rate.hi.tolist(),
                "pose_error_mm": pe.value.tolist(), "pose_error_lo": pe.lo.tolist(),
                "pose_error_hi": pe.hi.tolist(), "pose_error_n": pe.n.tolist(),
                "adds_mm": pa.value.tolist(),
                "sec_per_run_step": float(np.median(sec)) if sec else None,
                "sec_per_run_step_incl_compile": float(np.median(sec_compile)) if sec_compile else None,
                **part})
    write_json_atomic(out / "summary.json", summary)
    write_text_atomic(out / "summary.md", _summary_md(summary, exp))
    if plot and summary["groups"]:
        from .viz import experiment_figure
        experiment_figure(summary, out / "figure.png")
        experiment_figure(summary, out / "figure.pdf")
        if any("part_rate" in g for g in summary["groups"]):
            from .viz import parts_figure
            parts_figure(summary, out / "parts_figure.png")
            parts_figure(summary, out / "parts_figure.pdf")
    return summary


def _summary_md(summary: dict, exp: dict) -> str:
    steps = _steps_shown(summary["n_steps"])
    lines = [f"# {summary['name']}: {summary['title']}".rstrip(": "), "",
             f"{summary['db']} database, {summary['profile']} profile, "
             f"{exp['n_runs']} runs per object and variant, {summary['n_steps']} steps.", "",
             "Recognition rate (top-1) [95 % Wilson interval], then the pose error in mm (§6.1.3, "
             "mean over the runs that recognised the object) / ADD-S, per exploration step. "
             "s / run-step: the median wall time per run and step, compilation excluded.", "",
             "| variant | object | runs | " + " | ".join(f"step {s}" for s in steps) + " | s / run-step |",
             "|---|---|---:|" + "---:|" * len(steps) + "---:|"]
    for g in summary["groups"]:
        cells = []
        for s in steps:
            i = s - 1
            e = (f", {g['pose_error_mm'][i]:.1f} / {g['adds_mm'][i]:.1f} mm" if g["pose_error_n"][i]
                 else "")
            cells.append(f"{g['rate'][i]:.2f} [{g['rate_lo'][i]:.2f}, {g['rate_hi'][i]:.2f}]{e}")
        if g["sec_per_run_step"] is not None:
            tail = f" | {g['sec_per_run_step']:.3g} |"
        elif g["sec_per_run_step_incl_compile"] is not None:     # only a compiling chunk ran
            tail = f" | {g['sec_per_run_step_incl_compile']:.3g} (incl. compile) |"
        else:
            tail = " | |"
        lines.append(f"| {g['variant']} | {g['object']} | {g['runs']} | " + " | ".join(cells) + tail)
    if any("part_rate" in g for g in summary["groups"]):
        lines += ["", "Recognition by parts: a correct part (one of the true object's, as §6.2.2 counts it; "
                  "the records' npz also holds part_top5_placed, which requires its pose too) among the "
                  "top five of the largest region [95 % Wilson interval] / the share of a true part explored, per step (Fig. 19).", "",
                  "| variant | object | " + " | ".join(f"step {s}" for s in steps) + " |",
                  "|---|---|" + "---:|" * len(steps)]
        for g in summary["groups"]:
            if "part_rate" in g:
                lines.append(f"| {g['variant']} | {g['object']} | " + " | ".join(
                    f"{g['part_rate'][s - 1]:.2f} [{g['part_rate_lo'][s - 1]:.2f}, {g['part_rate_hi'][s - 1]:.2f}]"
                    f" / {g['explored'][s - 1]:.2f}" for s in steps) + " |")
    if exp.get("paper"):
        lines += ["", "## The paper reports", ""] + [f"- {p}" for p in exp["paper"]]
    return "\n".join(lines) + "\n"


def combine_summaries(sweep_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> str:
    """One Markdown table over the jobs of a hydra multirun directory: each job's overrides with
    its recognition rate at the last step (per group). Written to ``sweep_dir/sweep.md`` and
    ``sweep.csv``; returns the Markdown."""
    sweep = Path(sweep_dir)
    rows = []
    for sj in sorted(sweep.glob("**/summary.json")):
        s = json.loads(sj.read_text())
        job = sj.parent
        ov = job / ".hydra" / "overrides.yaml"
        overrides = ""
        if ov.exists():
            overrides = " ".join(x.strip("- \n") for x in ov.read_text().splitlines() if x.strip())
        for g in s["groups"]:
            last = s["n_steps"] - 1
            rows.append({"job": str(job.relative_to(sweep)), "overrides": overrides, "variant": g["variant"],
                         "object": g["object"], "runs": g["runs"], "steps": s["n_steps"],
                         "rate_last": g["rate"][last], "rate_lo": g["rate_lo"][last],
                         "rate_hi": g["rate_hi"][last],
                         "pose_error_mm_last": g["pose_error_mm"][last] if g["pose_error_n"][last] else None})
    with open(sweep / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]) if rows else ["job"])
        w.writeheader()
        w.writerows(rows)
    md = ["| overrides | variant | object | runs | rate at last step | pose error (mm) |",
          "|---|---|---|---:|---:|---:|"]
    for r in rows:
        pe = f"{r['pose_error_mm_last']:.1f}" if r["pose_error_mm_last"] is not None else ""
        md.append(f"| {r['overrides'] or '(defaults)'} | {r['variant']} | {r['object']} | {r['runs']} | "
                  f"{r['rate_last']:.2f} [{r['rate_lo']:.2f}, {r['rate_hi']:.2f}] | {pe} |")
    text = "\n".join(md) + "\n"
    write_text_atomic(Path(out) if out else sweep / "sweep.md", text)
    return text


def sweep_errors(config) -> list[str]:
    """Validate every job of a hydra multirun before the first one starts: expand the sweep's
    overrides (``a=1,2 b=x,y``: the four combinations, as hydra's basic sweeper does), compose
    each job's config and check it with :func:`experiment_from_config`. Returns one line per
    invalid job, naming its overrides and the field; empty when every job is valid."""
    import itertools

    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    task = list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    parsed = OverridesParser.create().parse_overrides(task)
    choices = [[f"{o.get_key_element()}={v}" for v in o.sweep_string_iterator()] if o.is_sweep_override()
               else [o.input_line] for o in parsed]
    loader = GlobalHydra.instance().config_loader()
    errors = []
    for job in itertools.product(*choices):
        cfg = loader.load_sweep_config(config, list(job))
        plain = OmegaConf.to_container(cfg, resolve=False)
        plain.pop("hydra", None)
        plain = OmegaConf.to_container(OmegaConf.create(plain), resolve=True)
        if plain.get("experiment", {}).get("kind") == "descriptors":     # Fig. A1: no runs to check
            continue
        try:
            experiment_from_config(plain)
        except ConfigError as e:
            errors.append(f"{' '.join(job) or '(defaults)'}: {e}")
    return errors


try:  # hydra callbacks: check every job of a multirun before the first; the combined table at the end
    from hydra.experimental.callback import Callback as _Callback

    class SweepCheck(_Callback):
        """``hydra.callbacks.sweep_check._target_: tactile_jax.experiment.SweepCheck``: before a
        ``-m`` sweep runs its first job, every job's config is validated; one invalid job stops
        the sweep before any work (exit status 2), with one line per invalid job."""

        def on_multirun_start(self, config, **kwargs) -> None:
            errors = sweep_errors(config)
            if errors:
                print(f"config error: {len(errors)} job(s) of this sweep cannot run, so none was started:\n"
                      + "\n".join(f"  {e}" for e in errors), file=sys.stderr)
                raise SystemExit(2)

    class SweepTable(_Callback):
        """``hydra.callbacks.sweep_table._target_: tactile_jax.experiment.SweepTable``: after
        ``-m`` sweeps, writes ``sweep.md`` / ``sweep.csv`` in the sweep directory."""

        def on_multirun_end(self, config, **kwargs) -> None:
            d = Path(config.hydra.sweep.dir)
            if d.exists():
                print(combine_summaries(d))
except Exception:  # pragma: no cover - hydra may not import (a mismatched antlr4 runtime); the rest works without it
    pass
