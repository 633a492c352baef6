"""The part database (§5.2): database objects split into edge-defined sub-parts, and its cache.

The parts come from an autonomous tactile scan of each object
(:mod:`tactile_jax.exploration.edge_scan`, which builds and caches the database with
:func:`assemble_part_database`, :func:`write_part_database` and :func:`read_part_database`).
A sub-part is one edge segment (a cumulative edge split at its corners,
:mod:`tactile_jax.sensing.edge_segments`) with the object's surface points (its fine laser
cloud, §4.2) within ``surface_radius`` of the segment's points. Each part is stored in its own
frame (centroid and principal axes of its points) with its 6-DoF transform ``T_obj_part``, so
that a match of the part gives ``T_world_part`` and the object pose it implies is
``T_world_part · T_obj_part⁻¹``.

The parts form an :class:`~tactile_jax.ObjectDatabase` of their own (one "object" per part: fine
and coarse clouds in the part frame, the FPFH of the object's coarse points that fall in the
part, a distance field of the part's fine cloud), so Batch RANSAC and BRICPPF match regions
against parts unchanged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from ..config import to_dict
from ..files import set_aside, write_atomic, write_json_atomic
from ..geometry import build_distance_field
from .database import assemble_arrays, database_from_arrays

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Part:
    """One sub-part (NumPy, object frame unless stated).

    obj: index of its object in the source database; label: its edge label in the scan.
    edge_points: (E, 3) cumulative edge points; fine_idx, coarse_idx: indices into the object's
    fine and coarse clouds of the part's surface points; T_obj_part: (4, 4).
    """

    obj: int
    label: int
    edge_points: np.ndarray
    fine_idx: np.ndarray
    coarse_idx: np.ndarray
    T_obj_part: np.ndarray


def _principal_frame(p: np.ndarray) -> np.ndarray:
    mu = p.mean(0)
    _, vecs = np.linalg.eigh(np.cov((p - mu).T) + 1e-12 * np.eye(3))
    R = vecs[:, ::-1].copy()                           # x: the longest axis
    if np.linalg.det(R) < 0:
        R[:, 2] *= -1
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, mu
    return T


def parts_from_scan(edges_points: np.ndarray, edges_label: np.ndarray, fine: np.ndarray,
                    coarse: np.ndarray, obj: int, params) -> list[Part]:
    """Split one scanned object into parts: each label (edge segment, see
    :func:`~tactile_jax.sensing.edge_segments.split_at_corners`) with ``params.min_edge_points``
    edge points, with the fine and coarse points within ``params.surface_radius`` of its edge
    points (cKDTree). ``params``: the scan's settings
    (:class:`~tactile_jax.exploration.edge_scan.PartScanParams`)."""
    parts = []
    for lab in np.unique(edges_label[edges_label >= 0]):
        e = edges_points[edges_label == lab]
        if len(e) < params.min_edge_points:
            continue
        te = cKDTree(e)
        fi = np.nonzero(te.query(fine, distance_upper_bound=params.surface_radius)[0] < np.inf)[0]
        ci = np.nonzero(te.query(coarse, distance_upper_bound=params.surface_radius)[0] < np.inf)[0]
        if len(fi) < 10 or len(ci) < 3:
            continue
        parts.append(Part(obj, int(lab), e, fi, ci, _principal_frame(fine[fi])))
    return parts


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PartDatabase:
    """Parts as a database of their own, plus where each part sits on its object (a pytree).

    parts: an :class:`~tactile_jax.ObjectDatabase` with one entry per part (clouds in the part frame).
    part_object: (P,) int32 object index (into ``object_names``) of each part.
    T_obj_part: (P, 4, 4) each part's pose in its object's frame.
    object_names: the source database's names (static); n_points: (P,) fine points per part.
    part_class: (P,) int32 the index of each part's congruence class representative (a part of
    the same object; as built: every part its own class); evidence: (P,) each part's
    distinctiveness e_p in (0, 1] (as built: 1). Both come from the parts' fit matrix
    (:func:`~tactile_jax.analysis.with_part_statistics`), not from the scan, so they are not
    cached with it.
    """

    parts: object
    part_object: jax.Array
    T_obj_part: jax.Array
    object_names: tuple = field(metadata=dict(static=True))
    n_points: jax.Array = None
    part_class: jax.Array = None
    evidence: jax.Array = None

    @property
    def n_parts(self) -> int:
        return len(self.parts.names)

    def parts_per_object(self) -> dict[str, int]:
        po = np.asarray(self.part_object)
        return {n: int((po == i).sum()) for i, n in enumerate(self.object_names)}

    def classes_per_object(self) -> dict[str, int]:
        """The number of congruence classes of each object (its parts, where no classes are set)."""
        po = np.asarray(self.part_object)
        pc = np.arange(len(po)) if self.part_class is None else np.asarray(self.part_class)
        rep = pc == np.arange(len(po))
        return {n: int((rep & (po == i)).sum()) for i, n in enumerate(self.object_names)}


def assemble_part_database(db, parts: list[Part]) -> PartDatabase:
    """An :class:`PartDatabase` from the parts of objects of ``db`` (same database parameters)."""
    if not parts:
        raise ValueError("no parts: the scan found no cumulative edge with enough points "
                         "(PartScanParams.min_edge_points)")
    p = db.params
    built = []
    for part in parts:
        Tinv = np.linalg.inv(part.T_obj_part)
        fmask, cmask = np.asarray(db.fine_mask[part.obj]), np.asarray(db.coarse_mask[part.obj])
        fine = db.fine_cloud(part.obj)[part.fine_idx]
        fn = np.asarray(db.fine_normals[part.obj])[fmask][part.fine_idx]
        coarse = db.coarse_cloud(part.obj)[part.coarse_idx]
        cn = np.asarray(db.coarse_normals[part.obj])[cmask][part.coarse_idx]
        feats = np.asarray(db.features[part.obj])[cmask][part.coarse_idx]
        to = lambda x: x @ Tinv[:3, :3].T + Tinv[:3, 3]
        rot = lambda n: n @ Tinv[:3, :3].T
        fld = build_distance_field(to(fine), p.field_resolution, p.field_margin, p.far_resolution, p.far_margin)
        built.append(dict(fine=to(fine), fine_n=rot(fn), coarse=to(coarse), coarse_n=rot(cn), feats=feats,
                          field=fld))
    names = [f"{db.names[q.obj]}/{k}" for k, q in enumerate(parts)]
    # each part carries its object's mesh (the true geometry, for pictures; sensing uses ``db``'s)
    arrays = assemble_arrays(names, {n: db.mesh(q.obj) for n, q in zip(names, parts)}, built)
    pdb = database_from_arrays(arrays, names, p, {"kind": "parts"})
    P = len(parts)
    return PartDatabase(pdb, jnp.asarray([q.obj for q in parts], jnp.int32),
                        jnp.asarray(np.stack([q.T_obj_part for q in parts]), jnp.float32),
                        tuple(db.names), jnp.asarray([len(q.fine_idx) for q in parts], jnp.int32),
                        jnp.arange(P, dtype=jnp.int32), jnp.ones(P, jnp.float32))


def _database_arrays(d) -> dict[str, np.ndarray]:
    """The arrays of an ObjectDatabase under the names of its cache file (the inverse of
    ``database_from_arrays``); fields derived at construction are left out."""
    out = {f.name: np.asarray(getattr(d, f.name)) for f in dataclasses.fields(d)
           if not f.metadata.get("static") and not f.metadata.get("derived") and f.name != "field"}
    out.update({"field_" + k: np.asarray(v) for k, v in d.field._asdict().items()})
    return out


def part_database_key(db, profile, params, seed: int) -> str:
    """Cache key of a part database: the source database's content, the profile, the scan."""
    h = hashlib.sha256()
    h.update(b"tactile_jax-parts-v2")
    h.update(json.dumps([list(db.names), to_dict(db.params), to_dict(profile), to_dict(params), seed],
                        sort_keys=True, default=str).encode())
    h.update(np.ascontiguousarray(np.asarray(db.fine_points)).tobytes())
    return h.hexdigest()[:16]


def part_database_paths(out, key: str) -> tuple[Path, Path]:
    """The cache files of the part database with key ``key`` in folder ``out``: arrays, report."""
    out = Path(out)
    return out / f"parts-{key}.npz", out / f"parts-{key}.json"


def read_part_database(out, key: str, db) -> tuple[PartDatabase, dict] | None:
    """The cached part database ``key`` of ``db`` and its report, or None if it is not cached.
    A damaged entry is set aside as ``<name>.damaged`` (nothing is deleted), with a warning, and
    None is returned so that it is built again."""
    npz, js = part_database_paths(out, key)
    if not (npz.exists() and js.exists()):
        return None
    try:
        meta = json.loads(js.read_text())
        with np.load(npz) as z:
            a = {k: z[k] for k in z.files}
        extra = {k: a.pop(k) for k in ("part_object", "T_obj_part", "n_points")}
        pdb = database_from_arrays(a, meta["names"], db.params, {"kind": "parts"})
        P = len(extra["part_object"])
        return PartDatabase(pdb, jnp.asarray(extra["part_object"]), jnp.asarray(extra["T_obj_part"]),
                            tuple(db.names), jnp.asarray(extra["n_points"]),
                            jnp.arange(P, dtype=jnp.int32), jnp.ones(P, jnp.float32)), meta["report"]
    except Exception as e:          # damaged: set it aside (nothing is deleted) and build again
        set_aside(npz, js, what="part database cache", why=f"{type(e).__name__}: {e}")
        return None


def write_part_database(out, key: str, part_db: PartDatabase, report: dict) -> None:
    """Cache ``part_db`` and its report under ``key`` in folder ``out`` (atomic writes)."""
    npz, js = part_database_paths(out, key)
    npz.parent.mkdir(parents=True, exist_ok=True)
    p = part_db.parts
    arrays = _database_arrays(p)
    arrays.update(part_object=np.asarray(part_db.part_object), T_obj_part=np.asarray(part_db.T_obj_part),
                  n_points=np.asarray(part_db.n_points))
    write_atomic(npz, lambda f: np.savez_compressed(f, **arrays))
    write_json_atomic(js, {"names": list(p.names), "report": report})
