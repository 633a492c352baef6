"""The object database (§4.2, §4.3.2): built autonomously from meshes, cached on disk.

For every object, in its own frame (metres, origin at the bounding-box centre):

1. the simulated laser scanner (:mod:`.scanner`) scans the mesh until coverage stops growing;
2. a voxel-grid filter at ``fine_res`` (default 2.5 mm) gives the **fine cloud**, the
   ``PC_db,obj^cont`` against which contacts are scored (eq. 5);
3. normals are estimated on the fine cloud by PCA with radius ``normal_radius`` (7 mm, the
   paper's value, §6.1.4) and turned outward using the scanner's face normals;
4. a voxel-grid filter at ``coarse_res`` (default 4.5 mm) of the fine cloud gives the **coarse
   cloud** ``PC_db,obj^feat``; its normals are the renormalised voxel means of the fine normals;
5. FPFH (33 bins, :mod:`tactile_jax.geometry.fpfh`, in JAX) is computed on the coarse cloud with
   radius ``feature_radius`` (10 mm, §6.1.4);
6. a distance field (:mod:`tactile_jax.geometry.distance_field`) of the fine cloud.

All coarse features together form the **cumulative feature index** ``KT_db,cum^feat``: a
(F, 33) matrix with the object and coarse-point index of each row, searched by brute-force top-k
in the estimator. Clouds are stored padded to the largest object with validity masks, so that a
traced object id selects an object inside jit.

A database is cached as one ``.npz`` (plus a ``.json`` summary) named by a hash of the meshes and
the parameters, so that a second load skips the build.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import os
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from ..files import check_writable_dir, set_aside, write_atomic, write_json_atomic
from ..workers import Checkpoint, map_objects, mesh_received, mesh_to_send, uses_processes
from ..geometry.distance_field import DistanceField, build_distance_field, field_distance
from ..geometry.fpfh import FPFH_DIM, fpfh
from ..geometry.neighbors import radius_neighbors_kdtree
from ..geometry.normals import estimate_normals, orient_normals
from ..geometry.voxel import voxel_filter
from . import catalog
from .meshio import LoadOptions, LoadReport, load_folder
from ..config import from_dict
from .scanner import ScannerConfig, check_positive_fields, scan_object

FORMAT_VERSION = 2     # 2: the fields' winding-number table (field_wind)
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DatabaseParams:
    """Parameters of a database build (all lengths in metres). Part of the cache key.

    fine_res, coarse_res: voxel sides of the fine and coarse clouds.
    normal_radius, feature_radius: PCA-normal and FPFH search radii (paper: 7 mm and 10 mm).
    normal_k, feature_k: neighbourhood capacities for normals and features.
    field_resolution, field_margin: near distance-field grid (nodes per axis, reach).
    far_resolution, far_margin: far grid.
    wind_resolution: nodes per axis of the winding-number table of the coarse cloud over the
      near grid's box (the inside test of free space, geometry.field_inside).
    scanner: the laser scanner's settings.
    seed: the scanner's random seed (each object also folds in a hash of its name).
    """

    fine_res: float = 0.0025
    coarse_res: float = 0.0045
    normal_radius: float = 0.007
    feature_radius: float = 0.010
    normal_k: int = 48
    feature_k: int = 32
    field_resolution: int = 64
    field_margin: float = 0.02
    far_resolution: int = 48
    far_margin: float = 0.22
    wind_resolution: int = 32
    scanner: ScannerConfig = ScannerConfig()
    seed: int = 0

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    def __post_init__(self):
        check_positive_fields(self, skip=("seed",))
        for name in ("field_resolution", "far_resolution", "wind_resolution"):
            if getattr(self, name) < 8:
                raise ValueError(f"{name}: a distance field needs at least 8 nodes per axis "
                                 f"(its cells would be wider than the objects' features), got {getattr(self, name)!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed: expected int, got {self.seed!r}")

    @classmethod
    def from_dict(cls, d: dict | None, where: str = "db") -> "DatabaseParams":
        """Validated construction from a plain mapping (a hydra ``db.params`` group):
        :func:`tactile_jax.config.from_dict`, so an unknown key, a wrong type or a length that is
        not positive fails with a :class:`~tactile_jax.ConfigError` naming the field."""
        return from_dict(cls, d, where)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ObjectDatabase:
    """A built database as a JAX pytree. O objects, Nf/Nc padded fine/coarse points, F features.

    Arrays (object frame, metres):
      fine_points, fine_normals: (O, Nf, 3); fine_mask: (O, Nf) bool.
      coarse_points, coarse_normals: (O, Nc, 3); coarse_mask: (O, Nc) bool.
      features: (O, Nc, 33) FPFH of the coarse points (zeros where masked).
      field: stacked :class:`DistanceField` of the fine clouds, leading axis O.
      feat_matrix: (F, 33) the cumulative feature index; feat_obj, feat_point: (F,) int32 object
        and coarse-point index of each row.
      extents: (O, 3) bounding-box sides of the meshes.
      mesh_vertices: (O, V, 3), mesh_faces: (O, T, 3) int32 padded with zeros;
        mesh_n_vertices, mesh_n_faces: (O,) int32 counts — the true geometry, for sensing.
      feat_blocks: (B, FEATURE_BLOCK) int32, the rows of ``feat_matrix`` cut into blocks of
        :data:`FEATURE_BLOCK` rows that each hold one object's rows only (−1 past the object's
        last); object_blocks: (O, Bmax) int32, each object's blocks (−1 past its last). Derived
        from ``coarse_mask`` at construction (never stored in the cache): Batch RANSAC's per-object
        selection ranks the B · FEATURE_BLOCK real rows (93,134 in 207 blocks for paper45) instead
        of the O · Nc padded ones (45 × 6,747), :func:`feature_blocks`.
      known: (O,) bool, the objects an estimator may answer (all by default). An object marked
        unknown (:meth:`without`) stays in every array, so the simulator can still touch it and a
        run program compiled for this database serves it unchanged (the mask is data), but Batch
        RANSAC never proposes it, so no BRICPPF particle is ever of it: the database as if the
        object had not been scanned, for the open-set protocol (leave-one-out).
      neighbours: (O, K) int32 or None: each object's K nearest objects by shape in their own
        frames (:func:`shape_distances`; −1 where fewer than K others exist), which BRICPPF's
        ``transfer_top`` tries a good particle's pose on. None until :meth:`with_neighbours`
        computes it (derived, never cached).
    Static metadata: names, params, info (build statistics).
    """

    fine_points: jax.Array
    fine_normals: jax.Array
    fine_mask: jax.Array
    coarse_points: jax.Array
    coarse_normals: jax.Array
    coarse_mask: jax.Array
    features: jax.Array
    field: DistanceField
    feat_matrix: jax.Array
    feat_obj: jax.Array
    feat_point: jax.Array
    extents: jax.Array
    mesh_vertices: jax.Array
    mesh_faces: jax.Array
    mesh_n_vertices: jax.Array
    mesh_n_faces: jax.Array
    names: tuple[str, ...] = dataclasses.field(metadata=dict(static=True))
    params: DatabaseParams = dataclasses.field(metadata=dict(static=True))
    info: tuple = dataclasses.field(default=(), metadata=dict(static=True))
    known: jax.Array | None = None
    # derived from coarse_mask (see __post_init__), so no cache file stores them
    feat_blocks: jax.Array | None = dataclasses.field(default=None, metadata=dict(derived=True))
    object_blocks: jax.Array | None = dataclasses.field(default=None, metadata=dict(derived=True))
    neighbours: jax.Array | None = dataclasses.field(default=None, metadata=dict(derived=True))

    def __post_init__(self):
        if self.known is None:      # every object answerable; a traced value passes untouched
            object.__setattr__(self, "known", jnp.ones(len(self.names), bool))
        if self.feat_blocks is None or self.object_blocks is None:
            try:
                counts = np.asarray(self.coarse_mask).sum(1)
            except TypeError as e:     # a tracer (JAX's conversion errors are TypeErrors)
                raise ValueError("ObjectDatabase: feat_blocks and object_blocks are derived from a "
                                 "concrete coarse_mask; build the database outside jit and pass it "
                                 "in") from e
            blocks, per_object = feature_blocks(counts)
            object.__setattr__(self, "feat_blocks", jnp.asarray(blocks))
            object.__setattr__(self, "object_blocks", jnp.asarray(per_object))

    @property
    def n_objects(self) -> int:
        return len(self.names)

    def without(self, *names: str) -> "ObjectDatabase":
        """This database with the objects ``names`` marked unknown (see ``known``); the others keep
        their mark. Each name must be one of this database's (a typo would silently leave the
        object answerable, so it raises :class:`KeyError` naming the known ones)."""
        idx = [self.index(n) for n in names]
        return dataclasses.replace(self, known=jnp.asarray(self.known).at[jnp.asarray(idx, int)].set(False)
                                   if idx else self.known)

    def with_neighbours(self, k: int, n_points: int = 128) -> "ObjectDatabase":
        """This database with ``neighbours`` (O, k): for each object the k others of smallest
        :func:`shape_distances` (ties by id; −1 past the last where fewer than k others exist).
        Kept when ``neighbours`` already has k columns. Outside jit (the table is data a run
        program reads)."""
        if k < 1:
            raise ValueError(f"with_neighbours: k is a count of neighbour objects, at least 1, got {k}")
        if self.neighbours is not None and self.neighbours.shape[1] == k:
            return self
        d = shape_distances(self, n_points)
        np.fill_diagonal(d, np.inf)
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        take = np.take_along_axis(d, order, 1)
        nb = np.where(np.isfinite(take), order, -1).astype(np.int32)
        if nb.shape[1] < k:                     # fewer than k + 1 objects
            nb = np.concatenate([nb, np.full((nb.shape[0], k - nb.shape[1]), -1, np.int32)], 1)
        return dataclasses.replace(self, neighbours=jnp.asarray(nb))

    def known_names(self) -> tuple[str, ...]:
        """The names of the objects an estimator may answer."""
        k = np.asarray(self.known)
        return tuple(n for n, ok in zip(self.names, k) if ok)

    def index(self, name: str) -> int:
        """Object id of ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"object {name!r} is not in this database; it has {list(self.names)}") from None

    def mesh(self, i: int | str) -> trimesh.Trimesh:
        """The true mesh of object ``i`` (id or name), rebuilt from the stored arrays."""
        i = self.index(i) if isinstance(i, str) else int(i)
        v = np.asarray(self.mesh_vertices[i][: int(self.mesh_n_vertices[i])])
        f = np.asarray(self.mesh_faces[i][: int(self.mesh_n_faces[i])])
        mesh = trimesh.Trimesh(v, f, process=False)
        mesh.metadata["name"] = self.names[i]
        return mesh

    def fine_cloud(self, i: int) -> np.ndarray:
        return np.asarray(self.fine_points[i])[np.asarray(self.fine_mask[i])]

    def coarse_cloud(self, i: int) -> np.ndarray:
        return np.asarray(self.coarse_points[i])[np.asarray(self.coarse_mask[i])]

    def summary(self) -> dict:
        """What ``python -m tactile_jax.db info --json`` prints."""
        fine = np.asarray(self.fine_mask).sum(1)
        coarse = np.asarray(self.coarse_mask).sum(1)
        info = dict(self.info)
        return {
            "n_objects": self.n_objects,
            "names": list(self.names),
            "n_feature_points": int(self.feat_matrix.shape[0]),
            "fine_points": {n: int(c) for n, c in zip(self.names, fine)},
            "coarse_points": {n: int(c) for n, c in zip(self.names, coarse)},
            "field_resolution": int(self.field.dist.shape[-1]),
            "field_cell_mm": {n: round(float(c) * 1e3, 3) for n, c in zip(self.names, np.asarray(self.field.cell))},
            "fine_res_mm": self.params.fine_res * 1e3,
            "coarse_res_mm": self.params.coarse_res * 1e3,
            "build_seconds": info.get("build_seconds"),
            "scans": info.get("scans"),
            "cache_file": info.get("cache_file"),
            "skipped": [list(x) for x in info.get("skipped", ())],
        }


@jax.jit
def _mean_distances(field: DistanceField, sample: jax.Array) -> jax.Array:
    """(O, n, 3) points of each object → (O, O): row a, column b the mean distance of a's points
    to b's field; objects 16 at a time, so memory stays O · 16 · n lookups."""
    objs = jnp.arange(sample.shape[0])

    def row(p):
        return jax.vmap(lambda o: jnp.mean(jax.vmap(lambda q: field_distance(field, q, o))(p)))(objs)
    return jax.lax.map(row, sample, batch_size=16)


def shape_distances(db: ObjectDatabase, n_points: int = 128) -> np.ndarray:
    """(O, O) float64: how far apart two objects' surfaces are when their frames coincide,
    s(a, b) = mean over ``n_points`` coarse points p of a of d_b(p), plus the same from b to a
    (d_b: b's distance field, eq. 5's distance; the points evenly strided through each object's
    coarse cloud, so the measure is deterministic). Objects whose frames are comparable, such as
    a catalog's size or proportion variants (stretched about the bounding-box centre, the frame's
    origin), are near one another; for unrelated meshes the measure is merely large. One field
    lookup per point, O² · ``n_points`` in all (1.3e8 at 1,000 objects)."""
    if n_points < 1:
        raise ValueError(f"shape_distances: n_points must be at least 1, got {n_points}")
    mask = np.asarray(db.coarse_mask)
    counts = mask.sum(1)
    # the valid coarse points first (the mask's valid entries need not come first), then every
    # object's points strided evenly through its own count
    first = np.argsort(~mask, axis=1, kind="stable")
    pick = np.floor(np.linspace(0, 1, n_points, endpoint=False)[None, :] * counts[:, None]).astype(np.int64)
    sample = np.take_along_axis(np.asarray(db.coarse_points), np.take_along_axis(first, pick, 1)[..., None], 1)
    d = np.asarray(_mean_distances(db.field, jnp.asarray(sample, jnp.float32)), np.float64)
    empty = counts == 0
    d[empty, :] = np.inf
    d[:, empty] = np.inf
    return d + d.T


#: rows per block of :func:`feature_blocks` (static): at least the per-object quota W // O from
#: 6 objects up (66 rows at 45), and short enough that a block's sort is cheap
FEATURE_BLOCK = 512


def feature_blocks(counts, block: int = FEATURE_BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """The rows of a feature index laid out object by object (``counts[o]`` rows of object o, in
    order, as :func:`assemble_arrays` lays them) cut into blocks of ``block`` rows that never
    straddle two objects: (B, block) int32 rows, −1 past an object's last row, and (O, Bmax)
    int32 the block ids of each object, −1 past its last (Bmax ≥ 1; an object without rows has
    none). B = Σ ceil(counts / block) (NumPy; fixed by the database, so static in a program)."""
    counts = np.asarray(counts, np.int64)
    offset = np.cumsum(counts) - counts
    n_blocks = -(-counts // block)
    rows, per_object = [], np.full((len(counts), max(1, int(n_blocks.max(initial=0)))), -1, np.int32)
    for o, (c, off, nb) in enumerate(zip(counts, offset, n_blocks)):
        for j in range(nb):
            r = np.arange(j * block, (j + 1) * block)
            per_object[o, j] = len(rows)
            rows.append(np.where(r < c, off + r, -1))
    table = np.asarray(rows, np.int32).reshape(-1, block) if rows else np.full((1, block), -1, np.int32)
    return table, per_object


# ----------------------------------------------------------------------------- build
def _object_seed(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


def _bucket(n: int, b: int = 1024) -> int:
    return max(b, -(-n // b) * b)


def _padded_neighbourhoods(points: np.ndarray, idx: np.ndarray, valid: np.ndarray, cap: int):
    """A cloud and its (N, K) neighbourhoods padded to ``cap`` rows: padding points at the
    origin, each its own (invalid) neighbour."""
    n, k = idx.shape
    own = np.arange(cap, dtype=np.int32)[:, None]
    return (np.pad(points, ((0, cap - n), (0, 0))), np.concatenate([idx, np.broadcast_to(own[n:], (cap - n, k))]),
            np.pad(valid, ((0, cap - n), (0, 0))))


def build_object(mesh: trimesh.Trimesh, params: DatabaseParams, rng: np.random.Generator) -> dict:
    """Scan one mesh and compute its clouds, features and distance field (NumPy out)."""
    scan = scan_object(mesh, params.scanner, rng)
    fine, scan_n = voxel_filter(scan.points, params.fine_res, scan.normals)
    idx, valid = radius_neighbors_kdtree(fine, params.normal_radius, params.normal_k)
    # padded to a multiple of 4,096 points: one compiled program per bucket, not one per object
    # (the 45 objects' fine clouds compiled 45 programs, 10 s of a 80 s build)
    n = len(fine)
    p, ii, vv = _padded_neighbourhoods(fine, idx, valid, _bucket(n, 4096))
    ref = np.pad(scan_n, ((0, len(p) - n), (0, 0)))
    n_pca, _ = estimate_normals(jnp.asarray(p, jnp.float32), jnp.asarray(ii), jnp.asarray(vv))
    fine_n = np.asarray(orient_normals(n_pca, jnp.asarray(ref, jnp.float32)), np.float64)[:n]
    coarse, coarse_n = voxel_filter(fine, params.coarse_res, fine_n)
    feats = compute_features(coarse, coarse_n, params.feature_radius, params.feature_k)
    fld = build_distance_field(fine, params.field_resolution, params.field_margin,
                               params.far_resolution, params.far_margin, (coarse, coarse_n), params.wind_resolution)
    return dict(fine=fine, fine_n=fine_n, coarse=coarse, coarse_n=coarse_n, feats=feats,
                field=fld, n_scans=len(scan.positions))


def compute_features(points: np.ndarray, normals: np.ndarray, radius: float, k: int) -> np.ndarray:
    """FPFH of a cloud (NumPy in/out): cKDTree neighbourhoods, JAX kernel, bucketed padding."""
    n = len(points)
    idx, valid = radius_neighbors_kdtree(points, radius, k)
    p, ii, vv = _padded_neighbourhoods(points, idx, valid, _bucket(n))
    nr = np.pad(normals, ((0, len(p) - n), (0, 0)))
    out = fpfh(jnp.asarray(p, jnp.float32), jnp.asarray(nr, jnp.float32), jnp.asarray(ii), jnp.asarray(vv))
    return np.asarray(out)[:n]


def _pad_stack(arrays: list[np.ndarray], dtype) -> tuple[np.ndarray, np.ndarray]:
    cap = max(len(a) for a in arrays)
    out = np.zeros((len(arrays), cap) + arrays[0].shape[1:], dtype)
    mask = np.zeros((len(arrays), cap), bool)
    for i, a in enumerate(arrays):
        out[i, : len(a)] = a
        mask[i, : len(a)] = True
    return out, mask


def assemble_arrays(names, meshes, built) -> dict[str, np.ndarray]:
    """Pad and stack the per-object build results into the arrays of the cache file (also the
    part database's assembly: each part is one entry, with its object's mesh)."""
    fp, fm = _pad_stack([b["fine"] for b in built], np.float32)
    fn, _ = _pad_stack([b["fine_n"] for b in built], np.float32)
    cp, cmask = _pad_stack([b["coarse"] for b in built], np.float32)
    cn, _ = _pad_stack([b["coarse_n"] for b in built], np.float32)
    ft, _ = _pad_stack([b["feats"] for b in built], np.float32)
    mv, _ = _pad_stack([np.asarray(meshes[n].vertices) for n in names], np.float32)
    mf, _ = _pad_stack([np.asarray(meshes[n].faces) for n in names], np.int32)
    obj = np.concatenate([np.full(len(b["coarse"]), i, np.int32) for i, b in enumerate(built)])
    pt = np.concatenate([np.arange(len(b["coarse"]), dtype=np.int32) for b in built])
    arrays = dict(fine_points=fp, fine_normals=fn, fine_mask=fm, coarse_points=cp,
                  coarse_normals=cn, coarse_mask=cmask, features=ft,
                  feat_matrix=ft[obj, pt], feat_obj=obj, feat_point=pt,
                  extents=np.array([meshes[n].extents for n in names], np.float32),
                  mesh_vertices=mv, mesh_faces=mf,
                  mesh_n_vertices=np.array([len(meshes[n].vertices) for n in names], np.int32),
                  mesh_n_faces=np.array([len(meshes[n].faces) for n in names], np.int32))
    for k in DistanceField._fields:
        arrays["field_" + k] = np.stack([np.asarray(getattr(b["field"], k)) for b in built])
    return arrays


def database_from_arrays(arrays, names, params, info) -> ObjectDatabase:
    """An :class:`ObjectDatabase` from the arrays of :func:`assemble_arrays` (or a cache file).
    ``arrays`` is emptied on the way: each NumPy array is dropped once its JAX copy exists, so a
    large database (6.5 GB at 1,000 objects) is never held twice in full."""
    a = {}
    for k in list(arrays):
        a[k] = jnp.asarray(arrays.pop(k))
    field = DistanceField(*(a.pop("field_" + k) for k in DistanceField._fields))
    return ObjectDatabase(field=field, names=tuple(names), params=params,
                          info=tuple(sorted(info.items())), **a)


# ----------------------------------------------------------------------------- cache
def default_cache_dir() -> Path:
    """``$TACTILE_JAX_CACHE``, else ``$XDG_CACHE_HOME/tactile_jax``, else ``~/.cache/tactile_jax``."""
    if os.environ.get("TACTILE_JAX_CACHE"):
        return Path(os.environ["TACTILE_JAX_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "tactile_jax"


@contextlib.contextmanager
def cache_lock(path: str | os.PathLike):
    """An exclusive lock on ``<path>.lock`` across processes (POSIX; elsewhere no lock), held
    while one process builds a cache file that others would otherwise build too. The holder
    writes its process id into the file. A process that finds the lock held by its own parent
    raises instead of waiting: that is a build's worker process importing an unguarded script
    again (its parent waits on the workers, which would wait on the parent's lock forever)."""
    path = Path(path)
    try:
        import fcntl
        path.parent.mkdir(parents=True, exist_ok=True)
        f = open(path.with_suffix(".lock"), "a+")
    except (ImportError, OSError):
        yield
        return
    with f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip()
            if holder == str(os.getppid()):
                raise RuntimeError(
                    f"{path.name}: the parent process ({holder}) holds this cache's lock while it waits for this "
                    "one: a worker process of a parallel build (jobs > 1) is running the main script again. Put "
                    "the script's top level under `if __name__ == \"__main__\":` (worker processes import the "
                    "main module), or build with jobs=1") from None
            fcntl.flock(f, fcntl.LOCK_EX)        # another build of the same file: wait for it
        try:
            f.seek(0), f.truncate(), f.write(str(os.getpid())), f.flush()
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def database_key(meshes: dict[str, trimesh.Trimesh], params: DatabaseParams) -> str:
    """Hash of the meshes (names, vertices, faces) and the parameters: the cache key."""
    h = hashlib.sha256()
    h.update(f"tactile_jax-db-v{FORMAT_VERSION}".encode())
    h.update(json.dumps(params.to_json(), sort_keys=True).encode())
    for name, m in meshes.items():
        h.update(name.encode())
        h.update(np.ascontiguousarray(np.round(np.asarray(m.vertices, np.float64), 9)).tobytes())
        h.update(np.ascontiguousarray(np.asarray(m.faces, np.int64)).tobytes())
    return h.hexdigest()[:16]


def _cache_paths(out: Path, label: str, key: str) -> tuple[Path, Path]:
    stem = f"db-{label}-{key}"
    return out / f"{stem}.npz", out / f"{stem}.json"


def build_database(meshes: dict[str, trimesh.Trimesh], params: DatabaseParams = DatabaseParams(),
                   label: str = "custom", out: str | os.PathLike | None = None, use_cache: bool = True,
                   progress: bool = True, rebuild: bool = False, jobs: int = 1) -> ObjectDatabase:
    """Build (or load from the cache) the database of ``meshes`` (name -> mesh, object frame).

    Args:
      label: a readable part of the cache file name (the subset or folder name).
      out: cache folder (default :func:`default_cache_dir`). It is checked to be a writable
        folder before the build starts, so a build is never thrown away at the end.
      use_cache: ``False`` builds in memory and reads and writes nothing.
      rebuild: build again and replace the cache entry.
      jobs: objects built at once, each in its own CPU process (``0``: one per CPU;
        :func:`tactile_jax.workers.map_objects`). The result is the same array for array: an
        object's scan is seeded by its name, not by its place in the build.

    A cache entry that cannot be read (damaged, truncated, another format) is moved aside to
    ``<name>.damaged`` with a warning naming it, and the database is built again.
    """
    if not meshes:
        raise ValueError("build_database needs at least one mesh")
    if not isinstance(jobs, int) or jobs < 0:
        raise ValueError(f"build_database: jobs must be an integer ≥ 0 (0: one process per CPU), got {jobs!r}")
    out = Path(out) if out is not None else default_cache_dir()
    key = database_key(meshes, params)
    npz, js = _cache_paths(out, label, key)
    if not use_cache:
        return _build(meshes, params, label, key, None, None, progress, jobs)
    with cache_lock(npz):                      # parallel processes (pytest workers) wait for one build
        if npz.is_file() and not rebuild:
            try:
                return load_cached(npz)        # a read-only cache that holds the entry is fine
            except ValueError as e:
                set_aside(npz, what="database cache", why=e, then="building the database again")
        # checked before the build, not at the end of it
        check_writable_dir(out, "the database cache folder ($TACTILE_JAX_CACHE, or --out)")
        return _build(meshes, params, label, key, npz, js, progress, jobs)


def _build_one(job) -> dict:
    """One object's build: ``(name, mesh, params)``, or ``(name, (vertices, faces), params)`` in
    a worker process (NumPy in and out, so that it pickles)."""
    name, mesh, params = job
    b = build_object(mesh_received(mesh), params, _object_seed(params.seed, name))
    b["field"] = DistanceField(*(np.asarray(a) for a in b["field"]))
    return b


_BUILT_ARRAYS = ("fine", "fine_n", "coarse", "coarse_n", "feats")


def _built_to_arrays(b: dict) -> dict:
    """One object's build result (:func:`_build_one`) as named arrays, for its :class:`Checkpoint`."""
    return {**{k: b[k] for k in _BUILT_ARRAYS}, **{"field_" + f: getattr(b["field"], f) for f in DistanceField._fields},
            "n_scans": np.int64(b["n_scans"])}


def _built_from_arrays(a: dict) -> dict:
    return {**{k: a[k] for k in _BUILT_ARRAYS}, "field": DistanceField(*(a["field_" + f] for f in DistanceField._fields)),
            "n_scans": int(a["n_scans"])}


def build_checkpoint(npz: Path) -> Checkpoint:
    """Where a build of the cache entry ``npz`` keeps each object as it ends (``<entry>.parts/``,
    beside it; the entry's name holds the build's key), so that a build cut short goes on from
    the objects it had finished; removed once the entry is written."""
    return Checkpoint(npz.with_suffix(".parts"), _built_to_arrays, _built_from_arrays)


def _build(meshes, params, label, key, npz, js, progress, jobs=1) -> ObjectDatabase:
    """Build the database; write it to ``npz``/``js`` unless they are None (then each object is
    also kept as it ends, :func:`build_checkpoint`, and a cut build resumes)."""
    names = list(meshes)
    t0 = time.perf_counter()
    par = uses_processes(jobs, len(names))
    todo = [(n, mesh_to_send(meshes[n], par), params) for n in names]
    ck = build_checkpoint(npz) if npz is not None else None
    built = map_objects(_build_one, todo, names, jobs, desc=f"building database {label}", progress=progress,
                        checkpoint=ck)
    info = dict(build_seconds=round(time.perf_counter() - t0, 2), key=key, label=label,
                scans={n: b["n_scans"] for n, b in zip(names, built)})
    arrays = assemble_arrays(names, meshes, built)
    del built                                  # the per-object results are in the stacked arrays now
    if npz is not None:
        npz.parent.mkdir(parents=True, exist_ok=True)
        info["cache_file"] = str(npz)
        meta = dict(format=FORMAT_VERSION, names=names, params=params.to_json(), info=info)
        # atomic, per process: a killed build leaves no half file, parallel builds don't mix
        write_atomic(npz, lambda f: np.savez(f, __meta__=np.array(json.dumps(meta)), **arrays))
        ck.clear()
        db = database_from_arrays(arrays, names, params, info)
        write_json_atomic(js, db.summary())
        return db
    return database_from_arrays(arrays, names, params, info)


def _params_from_json(d: dict) -> DatabaseParams:
    d = dict(d)
    d["scanner"] = ScannerConfig(**d["scanner"])
    return DatabaseParams(**d)


def load_cached(path: str | os.PathLike) -> ObjectDatabase:
    """Load a database ``.npz`` written by :func:`build_database`."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            arrays = {k: z[k] for k in z.files if k != "__meta__"}
    except Exception as e:
        raise ValueError(f"{path}: not a readable tactile_jax database cache ({e})") from e
    if meta.get("format") != FORMAT_VERSION:
        raise ValueError(f"{path}: cache format {meta.get('format')} != {FORMAT_VERSION}; rebuild it")
    info = dict(meta["info"])
    info["cache_file"] = str(path)
    return database_from_arrays(arrays, meta["names"], _params_from_json(meta["params"]), info)


def load_database(objects: str | None = None, folder: str | os.PathLike | None = None,
                  params: DatabaseParams = DatabaseParams(), out: str | os.PathLike | None = None,
                  load_options: LoadOptions = LoadOptions(), skip_bad: bool = False,
                  progress: bool = True, use_cache: bool = True, rebuild: bool = False,
                  jobs: int = 1) -> ObjectDatabase:
    """The database of a catalog subset (``paper45``, ``paper5``, ``edges20``, ``features9``,
    ``all``), of a folder of user meshes, or of both; built once, then loaded from the cache
    (``use_cache``, ``rebuild``, ``jobs``: see :func:`build_database`).

    ``objects`` alone (``paper45`` when neither is given): the catalog subset. ``folder`` alone:
    its meshes (loaded with ``load_options``; ``skip_bad`` leaves out files that cannot be
    loaded, and the skip report travels in ``db.info``). Both: a mixed database, the subset's
    objects first (catalog order), then the folder's (by file name); ``load_options`` apply to the
    folder's meshes only. Names must be unique across the two: a folder file named like a catalog
    object is refused before anything is built, naming both, since renaming it silently would
    change which object a run's ``experiment.objects`` means.
    """
    if objects is None and folder is None:
        objects = "paper45"
    meshes: dict[str, trimesh.Trimesh] = {}
    labels: list[str] = []
    if objects is not None:
        meshes.update(catalog.make_subset(objects))
        labels.append(objects)
    skipped: list[tuple[str, str]] = []
    if folder is not None:
        found, report = load_folder(folder, load_options, skip_bad=skip_bad)
        skipped = report.skipped
        for path, reason in skipped:
            log.warning("skipped %s: %s", path, reason)
        clash = sorted(set(found) & set(meshes))
        if clash:
            raise ValueError(
                f"db: the folder {str(folder)!r} has a mesh named {clash[0]!r}, which is also an object of "
                f"the catalog subset {objects!r} ({len(clash)} such name(s): {', '.join(clash[:5])}); names must "
                "be unique in a mixed database: rename the file (its stem is the object's name)")
        meshes.update(found)
        labels.append(Path(folder).resolve().name or "folder")
    db = build_database(meshes, params, label="+".join(labels), out=out, progress=progress,
                        use_cache=use_cache, rebuild=rebuild, jobs=jobs)
    if skipped:   # the skip report of this load travels with the database
        db = dataclasses.replace(db, info=tuple(sorted({**dict(db.info), "skipped": tuple(skipped)}.items())))
    return db


__all__ = ["DatabaseParams", "ObjectDatabase", "build_database", "load_database", "load_cached",
           "default_cache_dir", "cache_lock", "database_key", "compute_features", "FPFH_DIM", "LoadReport"]
