"""Running an experiment: whole-run programs compiled once per static shape (real values and the
seed traced), chunks of runs sharded over the local devices, each finished chunk recorded.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..config import ConfigError, static_part, traced
from ..files import folder_lock, write_atomic, write_json_atomic
from ..metrics import ADDS_QUERY_POINTS, pose_error, pose_error_symmetric
from ..estimation.registry import BUILT_IN
from ..runs import PartsRunConfig, simulate_parts_run, simulate_run
from .config import ExperimentConfig, fit_exploration_radius, load_experiment_database, unknown_objects
from .records import RECORD_COLUMNS, claim_out_dir, read_records_setting_aside_damaged, slug
from .summary import summarise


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


_RUNNERS: dict = {}


# ----------------------------------------------------------------------------- db.shard
def object_lengths(tree, sizes: tuple[int, ...]) -> tuple:
    """Per leaf of ``tree`` (flattened order): its leading length when that is one of ``sizes``
    (the objects O, the feature rows F), else None. Static: the program slices padded leaves back
    to these lengths."""
    return tuple(a.shape[0] if a.ndim and a.shape[0] in sizes else None for a in jax.tree.leaves(tree))


def shard_objects(tree, mesh, lengths: tuple, axis: str = "runs"):
    """``tree`` on ``mesh``: each leaf with a length in ``lengths`` padded along its leading axis
    to a multiple of the mesh's ``axis`` size and split along it, the others replicated.

    ``db.shard``: a device holds 1/n of each per-object array (the distance fields, clouds,
    features, meshes and true geometry), split along the device axis the runs are split along,
    and XLA partitions the program over both (GSPMD), gathering what a device's runs need from
    the others. The padding is zeros and never read: the program first slices every padded leaf
    back (:func:`unshard_objects`), so it computes on exactly the unsharded shapes (45 objects:
    12, 12, 12 and 9 on 4 devices). A separate objects axis with the runs replicated over it
    (a (1, n) mesh) is what the issue first suggested; on XLA's CPU client (jax 0.10.2, 2 and 4
    forced devices) the whole-run program then never finished, idle, even with nothing split,
    so the runs' axis is shared."""
    from jax.sharding import NamedSharding, PartitionSpec as P
    n = mesh.shape[axis]
    split, whole = NamedSharding(mesh, P(axis)), NamedSharding(mesh, P())
    leaves, treedef = jax.tree.flatten(tree)
    out = []
    for a, length in zip(leaves, lengths):
        if length is None:
            out.append(jax.device_put(a, whole))
            continue
        host = np.asarray(a)
        pad = -(-length // n) * n - length
        out.append(jax.device_put(np.pad(host, [(0, pad)] + [(0, 0)] * (host.ndim - 1)), split))
        del host
    return jax.tree.unflatten(treedef, out)


def unshard_objects(tree, lengths: tuple):
    """Inside the program: every padded leaf of :func:`shard_objects` sliced back to its length."""
    leaves, treedef = jax.tree.flatten(tree)
    return jax.tree.unflatten(treedef, [a if n is None else a[:n] for a, n in zip(leaves, lengths)])


_TRACES = [0]


def fit_cells(fit_mm: np.ndarray, wrist_ids: bool) -> list[str]:
    """One step's fit statistics (mm, :data:`~tactile_jax.estimation.FIT_STATISTICS`) as record
    cells; the wrist-corrected one is empty where the cloud keeps no grasp ids (not +inf, which
    means "no answer")."""
    cells = [f"{x:.4f}" for x in fit_mm]
    return cells if wrist_ids else cells[:-1] + [""]


def run_program_stats() -> dict:
    """``{"programs": distinct whole-run programs this process holds, "traces": how often they
    were traced, "loaded": how many were read back traced from the exported-program cache}``. A
    program is traced (or read back) once per static shape, so ``traces + loaded == programs``
    unless something forced a retrace, and a sweep over real-valued parameters, seeds or sensor
    profiles adds at most one program."""
    loaded = sum(getattr(f, "loaded", 0) for f in _RUNNERS.values())
    return {"programs": len(_RUNNERS), "traces": _TRACES[0], "loaded": loaded}


def _runner(db, world, gripper, profile, cfg, seed: int, mesh, part_db=None, shard: bool = False):
    """jit(vmap(simulate_run)) over a chunk, with the chunk sharded along the mesh's runs axis
    and, with ``shard`` (``db.shard``) on several devices, the database and the true geometry
    split along it too (:func:`shard_objects`).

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
    from ..compile_cache import ExportedProgram
    parts = isinstance(cfg, PartsRunConfig)
    static = (static_part(cfg), static_part(profile), gripper.pad, parts and part_db.n_parts)
    sharded = shard and mesh.devices.size > 1
    sizes = (db.n_objects, db.feat_matrix.shape[0])
    db_len, world_len = (object_lengths(db, sizes), object_lengths(world, sizes[:1])) if sharded else (None, None)
    cache_key = static + (tuple(mesh.devices.flat), db_len, world_len)
    if cache_key not in _RUNNERS:
        def one(db_, world_, pdb_, cfg_, profile_, base_data, known, obj, run, T_true):
            if sharded:                                   # the padded shards back to the true lengths
                db_, world_ = unshard_objects(db_, db_len), unshard_objects(world_, world_len)
            base = jax.random.wrap_key_data(base_data)    # key data: an exported program takes no typed key
            # the objects the estimator may answer (the open-set protocol): data, so one program
            # serves every leave-one-out fold
            db_ = dataclasses.replace(db_, known=known)
            key = jax.random.fold_in(jax.random.fold_in(base, obj), run)
            if parts:
                r = simulate_parts_run(key, pdb_, world_, profile_, obj, T_true, cfg_, object_db=db_)
            else:
                r = simulate_run(key, db_, world_, gripper, profile_, obj, T_true, cfg_)
            err, ok = jax.vmap(lambda o, T: pose_error(db_, obj, T_true, o, T))(r.obj, r.T_world_obj)
            adds, _ = jax.vmap(lambda o, T: pose_error_symmetric(db_, obj, T_true, o, T,
                                                                 n_query=ADDS_QUERY_POINTS))(r.obj, r.T_world_obj)
            return r, err, adds, ok

        batched = jax.vmap(one, in_axes=(None,) * 6 + (0, 0, 0, 0))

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
    if sharded:
        db_r, world_r = shard_objects(db, mesh, db_len, "runs"), shard_objects(world, mesh, world_len, "runs")
    else:
        db_r, world_r = jax.device_put(db, replicated), jax.device_put(world, replicated)
    pdb_r = jax.device_put(part_db, replicated) if parts else None
    cfg_r, prof_r = jax.device_put(traced(cfg), replicated), jax.device_put(traced(profile), replicated)
    base = jax.device_put(jax.random.key_data(jax.random.key(seed)), replicated)

    def call(known: np.ndarray, obj: np.ndarray, run: np.ndarray, T: np.ndarray):
        """One chunk; ``known`` (chunk, O) bool: per run, the objects its estimator may answer."""
        return f(db_r, world_r, pdb_r, cfg_r, prof_r, base,
                 *[jax.device_put(jnp.asarray(a), runs_axis) for a in (known, obj, run, T)])

    return call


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


def objects_per_chunk(exp: ExperimentConfig) -> int:
    """The whole objects of one variant a chunk holds: ``experiment.chunk // n_runs`` (1: a
    chunk holds part of one object's runs)."""
    return max(1, exp.chunk // exp.n_runs)


def chunk_runs(exp: ExperimentConfig, n_devices: int) -> int:
    """The runs one compiled call holds: ``experiment.chunk`` (or, at least two objects' worth,
    whole objects of one variant), rounded up to a multiple of the devices it is sharded over."""
    per_chunk = objects_per_chunk(exp)
    size = min(exp.chunk, exp.n_runs) if per_chunk == 1 else per_chunk * exp.n_runs
    return -(-size // n_devices) * n_devices


def check_chunk(exp: ExperimentConfig, n_devices: int) -> None:
    """Refuse, before any work, a chunk whose runs per device exceed Batch RANSAC's
    :attr:`~tactile_jax.estimation.RansacParams.max_runs_per_call` in a whole-object variant."""
    per_device = chunk_runs(exp, n_devices) // n_devices
    for v in exp.variants:
        rp = getattr(getattr(v.run, "bricppf", None), "ransac", None)
        if rp is not None and per_device > rp.max_runs_per_call:
            raise ConfigError(
                f"experiment.chunk: {per_device} runs per device in variant {v.label!r}, but Batch RANSAC "
                f"ranks {rp.candidate_entries:,} candidate "
                f"entries per run, and past 2^31 in one call its 32-bit indexing overflows: set experiment.chunk "
                f"to at most {rp.max_runs_per_call * n_devices}, or estimator.ransac.triplet_batch lower "
                f"(registers that many triplets at a time; 3 allows "
                f"{dataclasses.replace(rp, triplet_batch=3).max_runs_per_call} runs per device)")


def database_for(db, cfg, tables: dict):
    """The database a run configuration's program reads: with the shape-neighbour table that
    ``estimator.transfer_top`` needs, without one otherwise, so that a variant's program, and its
    persisted copy, do not depend on which other variants share the experiment. ``tables`` keeps
    the databases with a table by K, so variants of one K share one computation (25-43 s at
    999 objects on 2 cores)."""
    p = getattr(cfg, "bricppf", None)
    if p is not None and cfg.estimator == "bricppf" and p.transfer_top:
        if p.transfer_k not in tables:
            tables[p.transfer_k] = db.with_neighbours(p.transfer_k)
        return tables[p.transfer_k]
    return dataclasses.replace(db, neighbours=None) if db.neighbours is not None else db


def _run_experiment(exp, out, db, progress, devices, max_chunks, plot) -> Path:
    from jax.sharding import Mesh
    from ..sensing import Gripper, PAD_72, PAD_324, true_geometry_from_database

    check_chunk(exp, len(devices) if devices is not None else jax.local_device_count())
    claim_out_dir(out, exp)
    rec_dir = out / "records"
    rec_dir.mkdir(exist_ok=True)
    db = db if db is not None else load_experiment_database(exp, progress=progress)
    for n in exp.objects:
        if n not in db.names:
            raise ConfigError(f"experiment.objects: {n!r} is not in the database {exp.db!r} "
                              f"(it has {', '.join(db.names[:8])}{', ...' if db.n_objects > 8 else ''})")
    try:        # the objects no run may answer (the open-set protocol's unknowns)
        known = np.asarray(db.without(*unknown_objects(exp, db)).known)
    except KeyError as e:
        raise ConfigError(f"experiment.open_set.unknown: {e.args[0]}") from None
    world = true_geometry_from_database(db, jobs=exp.db_jobs)
    gripper = Gripper(PAD_324 if exp.pads == 324 else PAD_72)
    profile = exp.sensor_profile()
    run_cfgs, parts_scan = fit_exploration_radius(db, [v.run for v in exp.variants], exp.parts_scan)
    part_db = None
    if exp.by_parts:
        from ..exploration import load_part_database
        part_db, report = load_part_database(db, world, profile, parts_scan, exp.seed, progress=progress)
        # the count-bias corrections read the parts' fit matrix (classes, distinctiveness): only
        # computed (and cached) when a variant uses them
        fits = [v.run.recognition.fitting for v in exp.variants if isinstance(v.run, PartsRunConfig)]
        if any(f.balance > 0 or f.distinct_weight > 0 for f in fits):
            from ..analysis import load_part_statistics
            part_db, stats = load_part_statistics(part_db, progress=progress)
            report = dict(report, **stats)
        write_json_atomic(out / "part_database.json", report)
    devs = list(devices) if devices is not None else jax.local_devices()
    mesh = Mesh(np.array(devs), ("runs",))
    n_dev = len(devs)
    # a chunk holds part of one object's runs, or (chunk ≥ 2 · n_runs) the runs of several whole
    # objects of one variant, so that an experiment over many objects fills a large device
    per_chunk = objects_per_chunk(exp)
    chunk = chunk_runs(exp, n_dev)                                     # a multiple of the devices

    rows_done, damaged = read_records_setting_aside_damaged(out, exp.n_steps)
    for msg in damaged:
        import warnings
        warnings.warn(msg, stacklevel=2)
    done = {(r["variant"], r["object"], int(r["run"])) for r in rows_done}
    todo = []        # chunks of (object, run) not yet recorded (whatever chunking wrote the others)
    for vi, v in enumerate(exp.variants):
        # an object unknown in every run already: leaving it out changes nothing
        names = [n for n in exp.objects if not (v.leave_out and not known[db.index(n)])]
        for g in range(0, len(names), per_chunk):
            left = [(n, r) for n in names[g:g + per_chunk] for r in range(exp.n_runs) if (v.label, n, r) not in done]
            for i in range(0, len(left), chunk):
                todo.append((vi, left[i:i + chunk]))
    total = sum(len(t[1]) for t in todo) + len(done)
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=total, initial=total - sum(len(t[1]) for t in todo), unit="run",
                   desc=exp.name, dynamic_ncols=True)
    poses = {}
    runners: dict[int, Any] = {}
    neighbour_dbs: dict[int, Any] = {}         # the database with a neighbour table, by its K
    compiled: set = set()
    if max_chunks is not None:
        todo = todo[:max_chunks]
    for vi, pairs in todo:
        v = exp.variants[vi]
        if vi not in runners:
            runners[vi] = _runner(database_for(db, run_cfgs[vi], neighbour_dbs), world, gripper, profile, run_cfgs[vi],
                                  exp.seed, mesh, part_db, exp.db_shard)
        first = vi not in compiled                # this call may compile (or reuse a runner)
        compiled.add(vi)
        n = len(pairs)
        names = [p[0] for p in pairs]
        runs = np.asarray([p[1] for p in pairs])
        objs = np.asarray([db.index(nm) for nm in names])
        what = slug(names[0]) if names[0] == names[-1] else f"{slug(names[0])}--{slug(names[-1])}"
        stem = f"{slug(v.label)}__{what}__{runs[0]:05d}-{runs[-1]:05d}"
        pad = np.concatenate([np.arange(n), np.full(chunk - n, n - 1)])   # one compiled chunk size
        for o in set(objs.tolist()) - set(poses):
            poses[o] = true_poses(exp.seed, o, exp.n_runs, exp.pose_offset)
        T_true = np.stack([poses[o][r] for o, r in zip(objs[pad], runs[pad])])
        # per run, the objects its estimator may answer: a left-out variant drops the run's own
        known_v = np.repeat(known[None], n, 0)
        if v.leave_out:
            known_v[np.arange(n), objs] = False
        if bar is not None:
            span = (f"{names[0]} · runs {runs[0]}-{runs[-1]}" if names[0] == names[-1]
                    else f"{names[0]} … {names[-1]} ({len(set(names))} objects)")
            bar.set_postfix_str(f"{v.label} · {span}" + (" (compiling)" if first else ""))
        t0 = time.perf_counter()
        r, err, adds, ok = runners[vi](known_v[pad], objs[pad].astype(np.int32), runs[pad].astype(np.int32), T_true)
        r, err, adds, ok = jax.tree.map(lambda a: np.asarray(a)[:n], (r, err, adds, ok))
        fit = None if exp.by_parts else np.asarray(r.answer_fit) * 1e3       # mm
        # the wrist-corrected fit needs the contacts' grasp ids: left empty for a cloud without them
        wrist_ids = not exp.by_parts and v.run.fusion.grasp_ids
        dt = time.perf_counter() - t0
        per = dt / (n * exp.n_steps)
        rows = []
        for i, (name, run) in enumerate(pairs):
            o = objs[i]
            for s in range(exp.n_steps):
                ans = int(r.obj[i, s])
                rows.append([v.label, name, int(run), s + 1, db.names[ans] if ans >= 0 else "",
                             int(ans == o), f"{err[i, s] * 1e3:.4f}" if ok[i, s] else "",
                             f"{adds[i, s] * 1e3:.4f}" if ok[i, s] else "", int(r.cloud_size[i, s]),
                             int(r.contact[i, s]), f"{per:.6g}", int(first),
                             int(r.part_top5[i, s]) if exp.by_parts else "",
                             f"{r.explored[i, s]:.4f}" if exp.by_parts else "",
                             f"{r.true_score[i, s]:.6g}", f"{r.answer_score[i, s]:.6g}",
                             *([""] * 4 if exp.by_parts else fit_cells(fit[i, s], wrist_ids))])

        def write_csv(f):
            w = csv.writer(f)
            w.writerow(RECORD_COLUMNS)
            w.writerows(rows)

        write_atomic(rec_dir / f"{stem}.npz", lambda f: np.savez_compressed(
            f, runs=runs, obj_true=objs, T_true=T_true[:n], obj=r.obj,
            T_world_obj=r.T_world_obj, score=r.score, contact=r.contact, cloud_size=r.cloud_size,
            pose_error=err, adds=adds, valid=ok, seconds=dt,
            true_score=r.true_score, answer_score=r.answer_score,
            **({"part_top5": r.part_top5, "part_top5_placed": r.part_top5_placed, "explored": r.explored}
               if exp.by_parts else {"fit_mm": fit, "known": known_v})))
        write_atomic(rec_dir / f"{stem}.csv", write_csv, mode="w")   # the csv marks the chunk done
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()
    summarise(out, plot=plot)
    return out
