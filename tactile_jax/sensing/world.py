"""The simulated world's true object geometry (what the sensors touch, never what estimators see).

Estimators only know the database clouds. The simulator touches the *true* meshes through

* a signed distance field per object (negative inside), 64³ over the mesh bounds plus a margin,
  for fast contact detection while the fingers close; its magnitude comes from a dense surface
  sample (300k points, cKDTree) within four cells of the surface and from a 4k-point subsample
  farther out; its sign from an inside test for watertight meshes, else from the outward normal
  of the closest sample; and
* the padded triangle buffers, for exact ray casting of the final tactile images.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import trimesh
from scipy.ndimage import distance_transform_edt
from scipy.spatial import cKDTree

from ..files import write_atomic
from ..geometry.distance_field import trilinear
from ..geometry.raycast import Triangles, triangles_from_mesh
from ..workers import Checkpoint, map_objects, mesh_received, mesh_to_send, uses_processes


class TrueGeometry(NamedTuple):
    """Stacked true geometry of O objects (object frames, metres).

    sdf: (O, G, G, G) signed distance at the nodes (negative inside).
    origin: (O, 3) position of node (0, 0, 0); cell: (O,) node spacing.
    tris: :class:`Triangles` with a leading object axis (O, F, 3) / (O, F).
    surface_points, surface_normals: (O, S, 3) an area-uniform sample of the surface with outward
      normals (where a simulated operator may steer a pad: the random grasps of §6.1.1-6.1.2).
    """

    sdf: jax.Array
    origin: jax.Array
    cell: jax.Array
    tris: Triangles
    surface_points: jax.Array
    surface_normals: jax.Array


def check_object_index(obj, n_objects: int, name: str = "obj") -> None:
    """Refuse a concrete object index outside ``0 .. n_objects - 1``, naming ``name``. Without
    this a gather clamps it: object 99 of a 5-object database silently becomes the last object,
    is sensed as that one and recognised as that one. A traced index (inside jit or vmap) passes:
    check it where it is made (``experiment.run_experiment`` takes names, not indices)."""
    if isinstance(obj, jax.core.Tracer):
        return
    a = np.asarray(obj)
    if not np.issubdtype(a.dtype, np.integer):
        raise TypeError(f"{name}: an object index must be an integer, got {a.dtype} ({a.tolist()})")
    bad = a[(a < 0) | (a >= n_objects)]
    if bad.size:
        raise IndexError(f"{name}: object index {bad.ravel()[0]} is out of range: this geometry has "
                         f"{n_objects} objects (indices 0-{n_objects - 1}); use db.index(name) to "
                         "look an object up by name")


def signed_distance_grid(mesh: trimesh.Trimesh, resolution: int = 64, margin: float = 0.03,
                         n_samples: int = 300_000, seed: int = 0):
    """(G, G, G) signed distances, origin (3,), cell () of one mesh (NumPy)."""
    pts, face = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    nrm = mesh.face_normals[face]
    lo, hi = mesh.bounds
    side = float(np.max(hi - lo)) + 2 * margin
    h = side / (resolution - 1)
    origin = (lo + hi) / 2 - side / 2
    ax = [origin[i] + h * np.arange(resolution) for i in range(3)]
    nodes = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    # exact-ish near the surface (dense sample), coarse far from it (a k-d tree query of a far
    # point in a dense tree is slow, and far values only need to be positive and roughly right)
    band = 4 * h
    # Only nodes that can lie within the band are queried (the others returned inf, and querying
    # them was 2/3 of the query time): a sample q in grid cell c is at least (|m - c| - √3) h
    # from node m, so a node whose index lies farther than band/h + √3 from every occupied cell
    # has no sample within the band. The same result as querying every node.
    cells = np.zeros((resolution,) * 3, bool)
    c = np.clip(np.floor((pts - origin) / h).astype(np.int64), 0, resolution - 1)
    cells[c[:, 0], c[:, 1], c[:, 2]] = True
    maybe = (distance_transform_edt(~cells) <= band / h + np.sqrt(3.0) + 1e-6).reshape(-1)
    dist = np.full(len(nodes), np.inf)
    idx = np.full(len(nodes), len(pts))
    dist[maybe], idx[maybe] = cKDTree(pts).query(nodes[maybe], distance_upper_bound=band, workers=-1)
    far = ~np.isfinite(dist)
    sub = np.random.default_rng(seed).choice(len(pts), min(len(pts), 4000), replace=False)
    d_far, i_far = cKDTree(pts[sub]).query(nodes[far], workers=-1)
    dist[far], idx[far] = d_far, sub[i_far]
    if mesh.is_watertight:   # inside/outside by ray parity (Embree when available)
        sign = np.where(mesh.contains(nodes), -1.0, 1.0)
    else:                    # open meshes: the side of the closest sample's outward normal
        sign = np.where(np.sum((nodes - pts[idx]) * nrm[idx], 1) < 0, -1.0, 1.0)
    return (sign * dist).reshape((resolution,) * 3).astype(np.float32), origin.astype(np.float32), np.float32(h)


def surface_sample(mesh: trimesh.Trimesh, n: int = 4096, seed: int = 0):
    """(n, 3) area-uniform surface points and (n, 3) outward face normals of one mesh (NumPy)."""
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return pts.astype(np.float32), mesh.face_normals[face].astype(np.float32)


def _object_geometry(job):
    """One mesh's SDF grid and surface sample (a worker process's task: NumPy in and out)."""
    mesh, resolution, margin, n_surface = job
    mesh = mesh_received(mesh)
    grid = tuple(np.asarray(a) for a in signed_distance_grid(mesh, resolution, margin))
    return grid, surface_sample(mesh, n_surface)


def _geometry_to_arrays(r) -> dict:
    (sdf_, origin, cell), (points, normals) = r
    return dict(sdf=sdf_, origin=origin, cell=cell, points=points, normals=normals)


def _geometry_from_arrays(a: dict):
    return (a["sdf"], a["origin"], a["cell"][()]), (a["points"], a["normals"])


def geometry_checkpoint(folder) -> Checkpoint:
    """Where a true-geometry build keeps each mesh's result as it ends (a folder of that build
    alone), so that a build cut short goes on from the meshes it had finished."""
    return Checkpoint(folder, _geometry_to_arrays, _geometry_from_arrays)


def build_true_geometry(meshes: list[trimesh.Trimesh], resolution: int = 64, margin: float = 0.03,
                        tri_capacity: int | None = None, n_surface: int = 4096, jobs: int = 1,
                        progress: bool = False, checkpoint: Checkpoint | None = None) -> TrueGeometry:
    """Stack the SDFs, triangle buffers and surface samples of ``meshes`` (in database order).
    ``jobs``: meshes done at once, each in its own CPU process (0: one per CPU; the same arrays
    as one after another, :func:`tactile_jax.workers.map_objects`). ``checkpoint``
    (:func:`geometry_checkpoint`): each mesh's result kept as it ends, so that a build cut short
    goes on from the meshes it had finished; the caller clears it."""
    par = uses_processes(jobs, len(meshes))
    todo = [(mesh_to_send(m, par), resolution, margin, n_surface) for m in meshes]
    names = [str(m.metadata.get("name", i)) for i, m in enumerate(meshes)]
    done = map_objects(_object_geometry, todo, names, jobs, desc="true geometry",
                       progress=progress, checkpoint=checkpoint)
    grids, surf = [d[0] for d in done], [d[1] for d in done]
    del done
    cap = tri_capacity or max(512, -(-max(len(m.faces) for m in meshes) // 512) * 512)
    tris = [triangles_from_mesh(m.vertices, m.faces, capacity=cap) for m in meshes]
    stack = lambda xs: jnp.asarray(np.stack([np.asarray(x) for x in xs]))   # one copy on the device, not one per object
    return TrueGeometry(stack([g[0] for g in grids]), stack([g[1] for g in grids]),
                        stack([g[2] for g in grids]),
                        Triangles(*(stack([getattr(t, f) for t in tris]) for f in Triangles._fields)),
                        stack([p for p, _ in surf]), stack([n for _, n in surf]))


WORLD_FORMAT = 1
_WORLDS: dict = {}


def _world_key(db, resolution: int, margin: float, n_surface: int) -> str:
    """Hash of the true meshes (their stored vertex and face arrays) and the geometry settings."""
    import hashlib
    h = hashlib.sha256(f"tactile_jax-world-v{WORLD_FORMAT}-{resolution}-{margin!r}-{n_surface}".encode())
    for a in (db.mesh_vertices, db.mesh_faces, db.mesh_n_vertices, db.mesh_n_faces):
        h.update(np.ascontiguousarray(np.asarray(a)).tobytes())
    return h.hexdigest()[:16]


def _read_world(path, n_objects: int, resolution: int) -> TrueGeometry | None:
    """A cached TrueGeometry, or None (with a warning) when the file is not a complete one."""
    import warnings
    try:
        with np.load(path) as z:
            a = {k: z[k] for k in z.files}
        g = TrueGeometry(a["sdf"], a["origin"], a["cell"],
                         Triangles(*(a["tris_" + f] for f in Triangles._fields)),
                         a["surface_points"], a["surface_normals"])
        ok = (int(a["format"]) == WORLD_FORMAT and g.sdf.shape == (n_objects,) + (resolution,) * 3
              and g.origin.shape == (n_objects, 3) and np.isfinite(g.sdf).all())
    except Exception as e:                      # truncated, foreign or older file
        warnings.warn(f"true geometry cache {path} unreadable ({e}); rebuilding it", stacklevel=3)
        return None
    if not ok:
        warnings.warn(f"true geometry cache {path} does not match the database; rebuilding it", stacklevel=3)
        return None
    return jax.tree.map(jnp.asarray, g)


def true_geometry_from_database(db, resolution: int = 64, margin: float = 0.03, n_surface: int = 4096,
                                cache: bool = True, jobs: int = 1) -> TrueGeometry:
    """The true geometry of every object of an :class:`~tactile_jax.ObjectDatabase`.

    Building it takes about 45 s for the 45 objects on two CPU cores (300k-point distance fields),
    so it is kept: in memory for the process, and on disk under the cache folder
    (``<cache>/world/world-<hash>.npz``, keyed by a hash of the true meshes and the settings,
    written atomically and checked on read; a bad file is rebuilt). ``cache=False`` always builds.
    ``jobs``: meshes built at once in CPU processes (0: one per CPU), for large databases.
    """
    if not cache:
        return build_true_geometry([db.mesh(i) for i in range(db.n_objects)], resolution, margin,
                                   n_surface=n_surface, jobs=jobs)
    key = _world_key(db, resolution, margin, n_surface)
    if key in _WORLDS:
        return _WORLDS[key]
    from ..objects.database import cache_lock, default_cache_dir
    path = default_cache_dir() / "world" / f"world-{key}.npz"
    with cache_lock(path):                   # parallel processes wait for one build
        g = _build_or_read(db, path, resolution, margin, n_surface, jobs)
    _WORLDS[key] = g
    return g


def _build_or_read(db, path, resolution, margin, n_surface, jobs=1) -> TrueGeometry:
    g = _read_world(path, db.n_objects, resolution) if path.exists() else None
    if g is None:
        # each mesh is kept as it ends (beside the file, named by its key): a build cut short
        # goes on from the meshes it had finished
        ck = geometry_checkpoint(path.with_suffix(".parts"))
        g = build_true_geometry([db.mesh(i) for i in range(db.n_objects)], resolution, margin,
                                n_surface=n_surface, jobs=jobs, progress=db.n_objects > 100, checkpoint=ck)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            arrays = {"format": np.int32(WORLD_FORMAT), "sdf": g.sdf, "origin": g.origin, "cell": g.cell,
                      "surface_points": g.surface_points, "surface_normals": g.surface_normals,
                      **{"tris_" + f: getattr(g.tris, f) for f in Triangles._fields}}
            # atomic, per process: no half file after a kill, parallel builds don't mix
            write_atomic(path, lambda f: np.savez(f, **{k: np.asarray(v) for k, v in arrays.items()}))
            ck.clear()
        except OSError as e:                                    # a read-only cache: keep going
            import warnings
            warnings.warn(f"true geometry not cached ({e})", stacklevel=2)
    return g


def sdf(geom: TrueGeometry, obj: jax.Array, p_obj: jax.Array) -> jax.Array:
    """Signed distance (negative inside) of one point in object ``obj``'s frame, ().

    Trilinear inside the grid; outside it, the distance to the grid box plus the clamped value
    (positive: no contact can happen there).
    """
    g = geom.sdf.shape[-1]
    u = (p_obj - geom.origin[obj]) / geom.cell[obj]
    uq = jnp.clip(u, 0.0, g - 1.0)
    val = trilinear(geom.sdf, uq, obj)
    out = jnp.sum(jnp.abs(u - uq)) * geom.cell[obj]
    return jnp.where(out > 0, out + jnp.abs(val), val)


def object_triangles(geom: TrueGeometry, obj: jax.Array) -> Triangles:
    """The triangle buffer of object ``obj`` (one slice; use outside per-point vmaps)."""
    return Triangles(*(a[obj] for a in geom.tris))
