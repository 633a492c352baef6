"""The configuration of an experiment: :class:`ExperimentConfig` and its variants, validated from a
composed hydra config by :func:`experiment_from_config` (errors name the field), and the
database it matches against.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..config import ConfigError, check_number, from_dict, to_dict
from ..estimation.batch_ransac import PAPER_CASES, RansacParams
from ..estimation.bricppf import BRICPPFParams
from ..estimation.diagnosis import FIT_STATISTICS
from ..estimation.part_recognition import PartRecognitionParams
from ..exploration import FollowParams, InfoGainParams, PartScanParams
from ..objects.catalog import object_names
from ..objects.database import DatabaseParams, load_database
from ..sensing import PROFILES, SensorProfile
from ..objects.meshio import MESH_SUFFIXES, LoadOptions
from ..runs import PartsRunConfig, RunConfig
from ..sensing.measure import FusionConfig


PAD_CHOICES = (72, 324)


@dataclass(frozen=True)
class Variant:
    """One estimator setting of an experiment: a label for tables and plots, and the run config.
    leave_out: the run's true object is marked unknown in the database (:meth:`ObjectDatabase.
    without`), the open-set protocol's leave-one-out (:class:`OpenSetConfig`)."""

    label: str
    run: "RunConfig | PartsRunConfig"
    leave_out: bool = False


#: the fit (mm) above which an answer is "not in the database", per sensor profile: chosen on
#: known objects only, so that at most 5 % of their runs are called unknown after 10 grasps
#: (experiments/open_set.py; experiments/results/open_set.md, 2026-12-24: ground from the
#: whole protocol on one GPU, 900 known runs of the 45 catalog objects at step 10, at today's
#: defaults; 0.97 of the 900 left-out and 0.95 of the 400 never-in runs above it; 1.7 % of the
#: 60 held-out Fig. 17 runs). Underwater from the whole protocol on one H100 at 20 steps with
#: certified free space (Fig. 15's best setting, where the known runs are recognised at 0.91
#: after 10 grasps): 5 % of the 900 known runs above 5.57 mm, 0.58 of the left-out and 0.36 of
#: the never-in runs (AUROC 0.86; the issue's 0.9 is not reached: the underwater contacts' fit
#: of a stand-in object is within the noise of the true one's). With the paper's free space it
#: is conservative: 0.2 % of the known and never-in runs and 9 % of the left-out runs above it.
#: A profile without an entry has no decision by default.
UNKNOWN_FIT_MM = {"ground": 1.79, "underwater": 5.57}
#: the calibrated thresholds of the other statistics, per profile, chosen the same way. The
#: wrist-corrected RMS underwater: the same H100 protocol (20 steps, certified free space, 2,200
#: runs, 2026-12-25) with the clouds' grasp ids kept: 5 % of the 900 known runs above 2.38 mm at
#: step 10, 0.59 of the left-out and 0.63 of the never-in runs (AUROC 0.885, the RMS's 0.860;
#: cross-validated 5 % / 58-60 % / 61-63 %; experiments/results/open_set.md)
UNKNOWN_FIT_MM_BY_STATISTIC = {"rms": UNKNOWN_FIT_MM, "p90": {}, "max": {}, "rms_wrist": {"underwater": 2.38}}
#: the fit statistic the calibrated thresholds are of: the RMS. On the GPU protocol at step 10
#: its AUROC is 0.986, the 90th percentile's 0.981 and the largest distance's 0.992, but the
#: largest distance's threshold (2.74 mm) called 5-12 % of held-out known runs unknown against
#: the RMS's 1.7-4 % (open_set.md): one far contact moves a maximum, not an RMS
DEFAULT_FIT_STATISTIC = "rms"


@dataclass(frozen=True)
class OpenSetConfig:
    """The "not in the database" decision and its protocol (issue 25).

    A step's answer is *unknown* when its fit (:func:`~tactile_jax.estimation.diagnosis.
    answer_fit`: how far the contacts lie from the answer's surface at the answer's pose, eq. 5's
    distances; ``statistic`` picks the RMS, the 90th percentile or the maximum) exceeds
    ``threshold_mm``. A known object's contacts lie on its surface up to the sensor's noise once
    the pose is found; an object that is not in the database leaves contacts that no database
    object fits, and the more of it is touched the larger the misfit. Every summary reports the
    rate of unknown answers beside top-1.

    statistic: ``rms``, ``p90``, ``max`` or ``rms_wrist`` (records keep all four: fit_mm,
      fit_p90_mm, fit_max_mm, fit_wrist_mm). ``rms_wrist`` is the RMS once each grasp's patch is
      moved by its MAP wrist offset under ``estimator.wrist_sigma`` (a profile whose every grasp
      carries its own wrist error, underwater); it reads the contacts' grasp ids, so it needs
      ``+fusion.grasp_ids=true`` (records leave it empty without them).
    threshold_mm: the threshold (mm); None: the sensor profile's calibrated value for the
      statistic (:data:`UNKNOWN_FIT_MM` for the RMS, :data:`UNKNOWN_FIT_MM_BY_STATISTIC`; where
      there is none, as for p90 and max, give one).
    unknown: database objects no estimator may answer in any run (the database as if they had
      never been scanned): runs on them ask the open-set question of objects outside the catalog.
    unknown_folder: every object of ``db.folder`` is unknown (with a catalog subset beside it, a
      mixed database: the subset is what is known; e.g. pybullet's meshes,
      :func:`~tactile_jax.objects.fetch_pybullet_objects`).
    leave_one_out: every variant runs twice on the same runs (keys, poses): as given, and with
      the run's true object marked unknown, recorded as the variant ``"<label> · left out"``.
    """

    threshold_mm: float | None = None
    statistic: str = DEFAULT_FIT_STATISTIC
    unknown: tuple[str, ...] = ()
    unknown_folder: bool = False
    leave_one_out: bool = False

    def __post_init__(self):
        if self.statistic not in FIT_STATISTICS:
            raise ConfigError(f"experiment.open_set.statistic: {self.statistic!r} is not one of {FIT_STATISTICS}")
        if self.threshold_mm is not None:
            check_number("experiment.open_set.threshold_mm", self.threshold_mm, lo=0, lo_open=True,
                         why="the fit residual above which an answer is 'not in the database'", error=ConfigError)

    def threshold(self, profile: str) -> float | None:
        """The threshold in mm: the given one, else the profile's calibrated one for the
        statistic (None if there is none)."""
        if self.threshold_mm is not None:
            return self.threshold_mm
        return UNKNOWN_FIT_MM_BY_STATISTIC[self.statistic].get(profile)


LEFT_OUT = " · left out"


@dataclass(frozen=True)
class ExperimentConfig:
    """A whole experiment (hashable, static). See the module docstring.

    name: the experiment (``fig14``); title: the figure's title. db: a catalog subset
    (``paper45``, ``paper5``, ``edges20``), or ``folder`` when ``db_folder`` names a folder of
    meshes alone; a subset with ``db_folder`` is one mixed database (the subset, then the folder).
    profile: ``ground`` or ``underwater``; pads: 72 or 324 sensels; sensor: ``(field, value)``
    pairs that replace real values of that profile (``sensor.sigma_sensel=0.01``: σ_sensel of eq. 2,
    ``sensor.eef_sigma_pos``, ``sensor.gain``, ... any real field of :class:`SensorProfile`). They
    are traced, so a sweep over them runs on one compiled program. objects: the explored objects.
    n_runs: runs per object and variant; chunk: runs vmapped at once (per device count; a chunk of
    at least 2 · n_runs holds the runs of several whole objects of one variant, to fill a GPU);
    pose_offset: the true pose's translation, uniform in ± this (m), its rotation uniform.
    paper: the paper's reported results, one line each, for ``summary.md``.
    db_jobs: CPU processes for the database's and the true geometry's build (``db.jobs``); not
    written in the manifest, since it does not change them.
    db_shard: split the database and the true geometry over the devices along their objects
    (``db.shard``), for databases too large for one device; the runs stay split over the same
    devices. Not in the manifest: the same runs, the same answers.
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
    open_set: OpenSetConfig = field(default_factory=OpenSetConfig)
    db_jobs: int = 1
    db_shard: bool = False

    @property
    def by_parts(self) -> bool:
        """Recognition by parts (§5): edge following with the 324-sensel pad, a part database."""
        return any(isinstance(v.run, PartsRunConfig) for v in self.variants)

    def __post_init__(self):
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
        self.sensor_profile()                         # SensorProfile checks the values themselves
        check_number("experiment.pose_offset", self.pose_offset, lo=0,
                     why="the true pose's translation range in metres", error=ConfigError)
        if self.n_runs < 1 or self.chunk < 1:
            raise ConfigError(f"experiment.n_runs and experiment.chunk must be ≥ 1, got {self.n_runs}, {self.chunk}")
        if self.open_set.unknown_folder and not self.db_folder:
            raise ConfigError("experiment.open_set.unknown_folder: marks the objects of db.folder unknown, "
                              "but no db.folder is given")
        if (self.open_set.unknown or self.open_set.unknown_folder or any(v.leave_out for v in self.variants)) \
                and self.by_parts:
            raise ConfigError("experiment.open_set: the open-set protocol marks objects of the object "
                              "database unknown; recognition by parts matches a part database instead")
        if self.open_set.statistic == "rms_wrist" and not self.by_parts \
                and not all(v.run.fusion.grasp_ids for v in self.variants):
            raise ConfigError("experiment.open_set.statistic: rms_wrist moves each grasp's contacts by its own "
                              "wrist offset and reads their grasp ids, which the cloud does not keep; add "
                              "+fusion.grasp_ids=true (or choose rms, p90 or max)")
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
        return dataclasses.replace(PROFILES[self.profile], **{k: float(v) for k, v in self.sensor})


def unknown_objects(exp: ExperimentConfig, db) -> tuple[str, ...]:
    """The objects of ``db`` that no run of ``exp`` may answer: ``open_set.unknown``, and with
    ``open_set.unknown_folder`` every object that is not of the catalog subset (the folder's)."""
    names = list(exp.open_set.unknown)
    if exp.open_set.unknown_folder:
        catalog = set(object_names(exp.db)) if exp.db != "folder" else set()
        names += [n for n in db.names if n not in catalog and n not in names]
    return tuple(names)


def sensor_fields() -> tuple[str, ...]:
    """The real-valued fields of :class:`SensorProfile` an experiment may override (``sensor.*``)."""
    return tuple(f.name for f in dataclasses.fields(SensorProfile) if f.type in (float, "float"))


def estimator_run_config(est: Mapping, n_steps: int, strategy: str, tries: int,
                         fusion: Mapping | None = None, where: str = "estimator",
                         follow: Mapping | None = None, scan: "PartScanParams | None" = None,
                         finish_part: bool = False, info_gain: Mapping | None = None):
    """A :class:`RunConfig` from an ``estimator`` group: ``name`` (bricppf or batch_ransac), an
    optional Batch RANSAC ``case`` (a-d, Fig. 13: sets N and R) and any :class:`BRICPPFParams`
    field (``ransac`` nested). Batch RANSAC alone uses the ``ransac`` fields."""
    est = dict(est or {})
    name = est.pop("name", "bricppf")
    if (name == "parts") != (strategy == "edges"):
        raise ConfigError(f"{where}.name: {name!r} with exploration.strategy {strategy!r}: recognition "
                          "by parts goes with edge following (estimator=parts exploration=edges), and only with it")
    if name == "parts":
        fp = from_dict(FollowParams, follow or {}, "exploration.follow")
        sp = dataclasses.replace(scan or PartScanParams(), follow=fp)
        return from_dict(PartsRunConfig, dict(n_steps=n_steps, follow=fp, scan=sp, finish_part=finish_part,
                                              recognition=from_dict(PartRecognitionParams, est, where)), "")
    case = est.pop("case", None)
    if case is not None:
        if case not in PAPER_CASES:
            raise ConfigError(f"{where}.case: {case!r} is not one of {sorted(PAPER_CASES)}")
        n, r = PAPER_CASES[case]
        est["ransac"] = {**(est.get("ransac") or {}), "n_triplets": n, "n_registrations": r}
    if name == "batch_ransac":      # alone, Batch RANSAC is the paper's (§4.3.2), not BRICPPF's inner one
        est["ransac"] = from_dict(RansacParams, est.get("ransac"), f"{where}.ransac")
    params = from_dict(BRICPPFParams, est, where)
    return from_dict(RunConfig, dict(n_steps=n_steps, strategy=strategy, tries=tries, estimator=name,
                                     fusion=from_dict(FusionConfig, fusion, "fusion"), bricppf=params,
                                     info_gain=from_dict(InfoGainParams, info_gain, "exploration.info_gain")), "")


# --------------------------------------------------------------------------- the config tree
# One frozen dataclass per hydra group of conf/ (their fields are the groups' keys), validated by
# one tactile_jax.config.from_dict: an unknown key or a wrong value fails naming the field. The
# estimator group is checked by the estimator's own parameter class (estimator_run_config),
# since which class that is depends on its ``name``.

@dataclass(frozen=True)
class DbGroup:
    """``db``: a catalog subset (``objects``), a ``folder`` of meshes, or both (one mixed
    database: the subset's objects, then the folder's; names unique), with the folder's loading options
    (:class:`~tactile_jax.LoadOptions`: scale, max_extent, max_size, center), the database's
    build ``params``, ``skip_bad`` (leave out meshes that cannot be loaded), the settings of
    the part database's scan (``parts``, edges20 experiments), ``jobs``: objects built at once
    in CPU processes, for the database and the true geometry (0: one per CPU; the same arrays as
    a serial build, so it is no part of the experiment's identity), and ``shard``: the database
    split over the local devices along its objects (the same runs: no part of the identity
    either)."""

    objects: str | None = None
    folder: str | None = None
    params: DatabaseParams = field(default_factory=DatabaseParams)
    scale: float = LoadOptions.scale
    max_extent: float | None = LoadOptions.max_extent
    max_size: float = LoadOptions.max_size
    center: bool = LoadOptions.center
    skip_bad: bool = False
    parts: PartScanParams = field(default_factory=PartScanParams)
    jobs: int = 1
    shard: bool = False

    def __post_init__(self):
        if not isinstance(self.jobs, int) or self.jobs < 0:
            raise ValueError(f"db.jobs: the objects built at once in CPU processes, an integer ≥ 0 "
                             f"(0: one per CPU), got {self.jobs!r}")
        if self.folder == "???":           # hydra's mark of a value nobody gave (conf/db/folder.yaml)
            raise ValueError("db.folder: db=folder needs the folder of meshes: add db.folder=/path/to/meshes")
        if not self.objects and not self.folder:
            raise ValueError("db: set db.objects (a catalog subset) or db.folder (a folder of meshes)")


def _sensor_group():
    """``sensor``: the profile's name, the pad (72 or 324 sensels) and, optionally, any real field of
    :class:`SensorProfile` to replace (``+sensor.sigma_sensel=0.01``); one source: the profile's fields."""
    real = [(name, float | None, field(default=None)) for name in sensor_fields()]
    return dataclasses.make_dataclass("SensorGroup", [("profile", str, field(default="ground")),
                                                      ("pads", int, field(default=72))] + real,
                                      frozen=True)


SensorGroup = _sensor_group()
SensorGroup.__module__ = __name__


@dataclass(frozen=True)
class ExplorationGroup:
    """``exploration``: ``strategy`` (random, cone, info_gain or edges), grasp ``tries`` until an
    active pad reports contact, next-best touch's settings (``info_gain``, with strategy
    info_gain only), and edge following's settings (``follow``, with strategy edges only);
    ``finish_part``: recognition by parts goes on exploring a part whose edge ended before its
    match passed the quality test (:class:`~tactile_jax.PartsRunConfig`, strategy edges only)."""

    strategy: str = "random"
    tries: int = 3
    follow: FollowParams | None = None
    finish_part: bool = False
    info_gain: InfoGainParams | None = None

    def __post_init__(self):
        if self.info_gain is not None and self.strategy != "info_gain":
            raise ValueError("exploration.info_gain: next-best-touch settings need exploration.strategy: info_gain")
        if self.follow is not None and self.strategy != "edges":
            raise ValueError("exploration.follow: edge-following settings need exploration.strategy: edges")
        if self.finish_part and self.strategy != "edges":
            raise ValueError("exploration.finish_part: finishing a part needs exploration.strategy: edges "
                             "(recognition by parts)")


@dataclass(frozen=True)
class VariantGroup:
    """One entry of ``experiment.variants``: a ``label``, its ``estimator`` group and, optionally,
    its ``exploration`` (``strategy``, ``tries``, ``info_gain``: replacing the experiment's
    exploration group's, so that one experiment compares strategies). A variant's estimator of
    the estimator group's ``name`` (or of no name) is that group with the variant's fields on
    top, so ``estimator.*`` on the command line reaches it; one of another name stands alone."""

    label: str | None = None
    estimator: Any = None
    exploration: Any = None


@dataclass(frozen=True)
class ExperimentGroup:
    """``experiment``: see :class:`ExperimentConfig` (``variants``: null means the ``estimator``
    group is the one variant)."""

    name: str = "experiment"
    title: str = ""
    objects: tuple[str, ...] = ()
    n_runs: int = 20
    n_steps: int = 40
    chunk: int = 20
    pose_offset: float = 0.05
    variants: tuple[VariantGroup, ...] | None = None
    paper: tuple[str, ...] = ()
    open_set: OpenSetConfig = field(default_factory=OpenSetConfig)

    def __post_init__(self):
        if self.n_steps < 1:
            raise ValueError(f"experiment.n_steps: expected an integer ≥ 1, got {self.n_steps!r}")


@dataclass(frozen=True)
class ConfigTree:
    """A whole composed config of ``python -m experiments.run`` (conf/config.yaml's groups)."""

    db: DbGroup
    sensor: SensorGroup = field(default_factory=SensorGroup)
    exploration: ExplorationGroup = field(default_factory=ExplorationGroup)
    estimator: Any = None
    experiment: ExperimentGroup = field(default_factory=ExperimentGroup)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    seed: int = 0
    hydra: Any = None


def _merged(base: Mapping, top: Mapping) -> dict:
    """``top`` over ``base``, nested mappings merged key by key."""
    out = dict(base)
    for k, v in top.items():
        out[k] = _merged(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def experiment_from_config(cfg: Mapping) -> ExperimentConfig:
    """The frozen :class:`ExperimentConfig` of a composed hydra config (as plain containers).

    The config is read into a :class:`ConfigTree` (groups ``db``, ``sensor``, ``exploration``,
    ``estimator``, ``experiment``, ``fusion``, plus ``seed``) by one
    :func:`~tactile_jax.config.from_dict`, so a wrong key or value fails with a
    :class:`~tactile_jax.ConfigError` naming the field. (The ``scale`` group of ``conf/`` sets
    ``experiment.n_runs`` etc. before this sees them.)
    """
    cfg = dict(cfg)
    cfg.setdefault("db", {"objects": "paper45"})
    if isinstance((cfg.get("experiment") or {}).get("objects"), str):     # objects=a,b on a command line
        cfg["experiment"] = dict(cfg["experiment"], objects=cfg["experiment"]["objects"].split(","))
    tree = from_dict(ConfigTree, cfg, "")
    db, exp, explo, sensor = tree.db, tree.experiment, tree.exploration, tree.sensor
    db_load = LoadOptions(scale=db.scale, max_extent=db.max_extent, max_size=db.max_size, center=db.center)
    fusion = to_dict(tree.fusion)
    follow = to_dict(explo.follow) if explo.follow is not None else None
    scan = db.parts
    args = (exp.n_steps, explo.strategy, explo.tries, fusion)
    info_gain = to_dict(explo.info_gain) if explo.info_gain is not None else None
    if exp.variants:
        vs = []
        group = dict(tree.estimator or {})
        for i, v in enumerate(exp.variants):
            est = dict(v.estimator or {})
            if est.get("name", group.get("name", "bricppf")) == group.get("name", "bricppf"):
                # the estimator group's own estimator: its fields (and the command line's
                # estimator.* overrides) hold where the variant sets none
                est = _merged(group, est)
            label = v.label or est.get("name", "bricppf")
            v_args, v_gain = args, info_gain
            if v.exploration:
                where = f"experiment.variants[{i}].exploration"
                bad = sorted(set(v.exploration) - {"strategy", "tries", "info_gain"})
                if bad:
                    raise ConfigError(f"{where}: {', '.join(bad)} cannot differ between variants "
                                      "(a variant may set strategy, tries and info_gain)")
                ve = from_dict(ExplorationGroup, {"strategy": explo.strategy, "tries": explo.tries,
                                                  **v.exploration}, where)
                if ve.strategy == "edges" or explo.strategy == "edges":
                    raise ConfigError(f"{where}.strategy: edge following is the experiment's whole "
                                      "exploration (exploration=edges), not a variant's")
                v_args = (exp.n_steps, ve.strategy, ve.tries, fusion)
                v_gain = to_dict(ve.info_gain) if ve.info_gain is not None else info_gain
            vs.append(Variant(str(label), estimator_run_config(est, *v_args, f"experiment.variants[{i}].estimator",
                                                               follow, scan, explo.finish_part, v_gain)))
    else:
        est = dict(tree.estimator or {})
        label = est.get("name", "bricppf") + (f" case {est['case']}" if est.get("case") else "")
        vs = [Variant(label, estimator_run_config(est, *args, follow=follow, scan=scan,
                                                  finish_part=explo.finish_part, info_gain=info_gain))]
    if exp.open_set.leave_one_out:      # the same runs with the true object present and left out
        vs = [w for v in vs for w in (v, Variant(v.label + LEFT_OUT, v.run, leave_out=True))]
    overrides = tuple(sorted((f.name, getattr(sensor, f.name)) for f in dataclasses.fields(sensor)
                             if f.name not in ("profile", "pads") and getattr(sensor, f.name) is not None))
    # the database's names, known before anything loads: the subset's, then the folder's file stems
    # (a file that fails to load later is named then, by run_experiment's own check)
    try:
        names = list(object_names(db.objects)) if db.objects else []
    except (KeyError, ValueError) as e:
        raise ConfigError(f"db.objects: {e}") from None
    label = repr(db.objects)
    if exp.open_set.unknown_folder and not db.folder:
        raise ConfigError("experiment.open_set.unknown_folder: marks the objects of db.folder unknown, but no "
                          "db.folder is given (add db.folder=/path/to/meshes)")
    if db.folder and not Path(db.folder).is_dir():
        names = None           # loading the folder says what is wrong with it, naming it
    elif db.folder:
        folder = Path(db.folder)
        names += sorted(p.stem for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
        label = f"{db.objects} + {folder}" if db.objects else repr(str(folder))
    for n in exp.objects if names is not None else ():
        if n not in names:
            raise ConfigError(f"experiment.objects: {n!r} is not in the {label} database")
    for n in exp.open_set.unknown if names is not None else ():
        if n not in names:
            raise ConfigError(f"experiment.open_set.unknown: {n!r} is not in the {label} database")
    return ExperimentConfig(name=exp.name, objects=exp.objects, variants=tuple(vs),
                            db=db.objects or "folder", db_folder=db.folder, profile=sensor.profile,
                            pads=sensor.pads, sensor=overrides, n_runs=exp.n_runs, chunk=exp.chunk,
                            seed=tree.seed, pose_offset=exp.pose_offset, title=exp.title, paper=exp.paper,
                            db_params=db.params, db_load=db_load, db_skip_bad=db.skip_bad,
                            parts_scan=scan if explo.strategy == "edges" else None, open_set=exp.open_set,
                            db_jobs=db.jobs, db_shard=db.shard)


def load_experiment_database(exp: ExperimentConfig, progress: bool = True):
    """The database an experiment matches against (built once, then cached)."""
    if exp.db_folder:          # a folder of meshes, alone or beside a catalog subset (mixed)
        return load_database(None if exp.db == "folder" else exp.db, folder=exp.db_folder,
                             params=exp.db_params, load_options=exp.db_load,
                             skip_bad=exp.db_skip_bad, progress=progress, jobs=exp.db_jobs)
    return load_database(exp.db, params=exp.db_params, progress=progress, jobs=exp.db_jobs)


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
