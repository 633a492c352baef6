"""The part database (§5.2): objects scanned by edge following, split into edge-defined sub-parts.

Each database object, at the origin of the world, is scanned with the simulated 324-sensel pad:
edge following (:mod:`.follow`) while a cumulative edge has open end points, and a jump by the
widest unexplored cone (§4.1.3) of the contact cloud once none is left (or contact is lost). The
scan is one ``lax.scan`` per object, vmapped over objects.

A sub-part is one edge segment (a cumulative edge split at its corners, :mod:`.segments`) with
the object's surface points (its fine laser cloud, §4.2) within ``surface_radius`` of the
segment's points. Each part is stored in its
own frame (centroid and principal axes of its points) with its 6-DoF transform ``T_obj_part``, so
that a match of the part gives ``T_world_part`` and the object pose it implies is
``T_world_part · T_obj_part⁻¹``.

The parts form an :class:`~tactile_jax.ObjectDatabase` of their own (one "object" per part: fine
and coarse clouds in the part frame, the FPFH of the object's coarse points that fall in the
part, a distance field of the part's fine cloud), so Batch RANSAC and BRICPPF match regions
against parts unchanged.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from ..config import param_tree
from ..exploration.cone import cone_directions, widest_cone
from ..files import check_writable_dir, write_atomic, write_json_atomic
from ..geometry import build_distance_field
from ..geometry.se3 import frame_from_z
from ..sensing.fusion import ContactCloud, add_points, empty_cloud
from ..sensing.gripper import PAD_324, PadSpec
from ..sensing.tactile import SensorProfile
from ..sensing.world import TrueGeometry
from .follow import EdgeState, FollowParams, follow_step, init_follow
from .segments import EdgeSplitParams, split_at_corners

log = logging.getLogger(__name__)


@param_tree
@dataclass(frozen=True)
class PartScanParams:
    """Settings of the autonomous part-database scan (a parameter pytree: reals traced, counts
    static). Lengths in metres.

    n_steps: scan steps per object (edge-following steps and cone jumps together; the paper scans
      "a few hundred iterations"). surface_radius: surface points this close to an edge belong to
      its part. min_edge_points: a label with fewer edge points is noise, not a part.
    s_obj_max: the largest object size (jumps start this far out along the cone's axis).
    n_directions: candidate cone axes. cloud_res, cloud_capacity: the scan's contact cloud.
    split: how cumulative edges are split at corners into the edges of parts
      (:mod:`.segments`); a recognition run splits its own edges the same way.
    """

    n_steps: int = 300
    surface_radius: float = 0.012
    min_edge_points: int = 12
    s_obj_max: float = 0.2
    n_directions: int = 256
    cloud_res: float = 0.004
    cloud_capacity: int = 4096
    follow: FollowParams = field(default_factory=FollowParams)
    split: EdgeSplitParams = field(default_factory=EdgeSplitParams)


class ScanState(NamedTuple):
    edges: EdgeState
    cloud: ContactCloud
    n_jumps: jax.Array


class ScanInfo(NamedTuple):
    contact: jax.Array
    jumped: jax.Array
    n_edge_points: jax.Array


def jump_pose(key, st: EdgeState, cloud: ContactCloud, T_world_obj, directions, params: PartScanParams):
    """The pad pose of a widest-unexplored-cone jump: ``s_obj_max`` out along the cone's axis,
    facing the cloud's centroid (the next press travels up to ``2 s_obj_max``). With an empty
    cloud the axis is random."""
    axis, _, vertex = widest_cone(cloud, directions)
    empty = ~jnp.any(cloud.mask)
    rnd = jax.random.normal(key, (3,))
    axis = jnp.where(empty, rnd / jnp.linalg.norm(rnd), axis)
    vertex = jnp.where(empty, T_world_obj[:3, 3], vertex)
    return frame_from_z(-axis, st.R[:, 0]), vertex + params.s_obj_max * axis


def needs_jump(prev: EdgeState, st: EdgeState, contact: jax.Array) -> jax.Array:
    """A cone (or part) jump is due: the press touched and no open end point is left, or it
    found no contact and there is nothing to regain from (no contact yet, or a regain failed)."""
    open_left = jnp.any(st.end_open & (st.end_label >= 0))
    return (~open_left & contact) | (~contact & (prev.regaining | ~st.regaining))


def command_jump(st: EdgeState, jump: jax.Array, R: jax.Array, t: jax.Array, s_obj_max: float) -> EdgeState:
    """Where ``jump``: the next press starts at pose (R, t) with no stand-off and travels up to
    ``2 s_obj_max``; no edge is being followed."""
    return st._replace(R=jnp.where(jump, R, st.R), t=jnp.where(jump, t, st.t),
                       current=jnp.where(jump, -1, st.current),
                       heading=jnp.where(jump, R[:, 0], st.heading),
                       standoff=jnp.where(jump, 0.0, st.standoff),
                       travel=jnp.where(jump, 2.0 * s_obj_max, st.travel),
                       regaining=st.regaining & ~jump, done=jnp.where(jump, False, st.done))


def scan_step(key, s: ScanState, geom, obj, T_world_obj, profile, directions, params: PartScanParams,
              pad: PadSpec = PAD_324):
    """One scan step: an edge-following step, then a cone jump is commanded if no open end point
    is left (or the press found no contact and nothing is known yet to regain from)."""
    k_follow, k_jump = jax.random.split(key)
    st, info = follow_step(k_follow, s.edges, geom, obj, T_world_obj, profile, params.follow, pad)
    cloud = add_points(s.cloud, info.contacts, info.contact_mask, params.cloud_res)
    jump = needs_jump(s.edges, st, info.contact)
    R, t = jump_pose(k_jump, st, cloud, T_world_obj, directions, params)
    st = command_jump(st, jump, R, t, params.s_obj_max)
    n_pts = jnp.sum(st.label >= 0)
    return ScanState(st, cloud, s.n_jumps + jump.astype(jnp.int32)), ScanInfo(info.contact, jump, n_pts)


def scan_object(key: jax.Array, geom: TrueGeometry, obj: jax.Array, profile: SensorProfile,
                params: PartScanParams = PartScanParams(), pad: PadSpec = PAD_324):
    """Scan one object at the world origin: ``params.n_steps`` steps as one ``lax.scan``.

    Returns the final :class:`ScanState` (cumulative edges and contact cloud) and the stacked
    :class:`ScanInfo`. vmap over ``key`` and ``obj`` for a database.
    """
    T = jnp.eye(4)
    directions = cone_directions(params.n_directions)
    k0, k_steps = jax.random.split(key)
    st0 = init_follow(jnp.eye(3), jnp.zeros(3), params.follow)
    cloud0 = empty_cloud(params.cloud_capacity)
    R, t = jump_pose(k0, st0, cloud0, T, directions, params)
    st0 = command_jump(st0, jnp.array(True), R, t, params.s_obj_max)
    s0 = ScanState(st0, cloud0, jnp.int32(0))
    keys = jax.vmap(lambda i: jax.random.fold_in(k_steps, i))(jnp.arange(params.n_steps))
    return jax.lax.scan(lambda s, k: scan_step(k, s, geom, obj, T, profile, directions, params, pad), s0, keys)


# ----------------------------------------------------------------------------- parts (host side)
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
                    coarse: np.ndarray, obj: int, params: PartScanParams) -> list[Part]:
    """Split one scanned object into parts: each label (edge segment, see
    :func:`~tactile_jax.edges.segments.split_at_corners`) with ``min_edge_points`` edge points,
    with the fine and coarse points within ``surface_radius`` of its edge points (cKDTree)."""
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
    """

    parts: object
    part_object: jax.Array
    T_obj_part: jax.Array
    object_names: tuple = field(metadata=dict(static=True))
    n_points: jax.Array = None

    @property
    def n_parts(self) -> int:
        return len(self.parts.names)

    def parts_per_object(self) -> dict[str, int]:
        po = np.asarray(self.part_object)
        return {n: int((po == i).sum()) for i, n in enumerate(self.object_names)}


def assemble_part_database(db, parts: list[Part]) -> PartDatabase:
    """An :class:`PartDatabase` from the parts of objects of ``db`` (same database parameters)."""
    from ..objects.database import assemble_arrays, database_from_arrays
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
    return PartDatabase(pdb, jnp.asarray([q.obj for q in parts], jnp.int32),
                        jnp.asarray(np.stack([q.T_obj_part for q in parts]), jnp.float32),
                        tuple(db.names), jnp.asarray([len(q.fine_idx) for q in parts], jnp.int32))


def _database_arrays(d) -> dict[str, np.ndarray]:
    """The arrays of an ObjectDatabase under the names of its cache file (the inverse of
    ``database_from_arrays``)."""
    import dataclasses
    out = {f.name: np.asarray(getattr(d, f.name)) for f in dataclasses.fields(d)
           if not f.metadata.get("static") and f.name != "field"}
    out.update({"field_" + k: np.asarray(v) for k, v in d.field._asdict().items()})
    return out


def build_part_database(key: jax.Array, db, geom: TrueGeometry, profile: SensorProfile,
                        params: PartScanParams = PartScanParams(), pad: PadSpec = PAD_324,
                        batch: int = 4) -> tuple[PartDatabase, dict]:
    """Scan every object of ``db`` (vmapped in batches of ``batch`` objects) and build its parts.

    Returns the :class:`PartDatabase` and a report: parts per object, jumps and edge points per
    object.
    """
    def scan_split(k, o):
        st, _ = scan_object(k, geom, o, profile, params, pad)
        return st, split_at_corners(st.edges.points, st.edges.label, params.split)

    run = jax.jit(jax.vmap(scan_split))
    O = db.n_objects
    parts, report = [], {"parts": {}, "jumps": {}, "edge_points": {}}
    for s in range(0, O, batch):
        ids = np.minimum(np.arange(s, s + batch), O - 1)           # pad the last batch: one shape
        keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.asarray(ids))
        st, segs = run(keys, jnp.asarray(ids, jnp.int32))
        for b, o in enumerate(ids[: min(batch, O - s)]):
            lab = np.asarray(segs[b])
            pts = np.asarray(st.edges.points[b])
            found = parts_from_scan(pts, lab, db.fine_cloud(int(o)), db.coarse_cloud(int(o)), int(o), params)
            parts += found
            name = db.names[int(o)]
            report["parts"][name] = len(found)
            report["jumps"][name] = int(st.n_jumps[b])
            report["edge_points"][name] = int((np.asarray(st.edges.label[b]) >= 0).sum())
    return assemble_part_database(db, parts), report


def part_database_key(db, profile: SensorProfile, params: PartScanParams, seed: int) -> str:
    """Cache key of a part database: the source database's content, the profile, the scan."""
    import hashlib
    import json
    from ..config import to_dict
    h = hashlib.sha256()
    h.update(b"tactile_jax-parts-v2")
    h.update(json.dumps([list(db.names), to_dict(db.params), to_dict(profile), to_dict(params), seed],
                        sort_keys=True, default=str).encode())
    h.update(np.ascontiguousarray(np.asarray(db.fine_points)).tobytes())
    return h.hexdigest()[:16]


def load_part_database(db, geom: TrueGeometry | None, profile: SensorProfile, params: PartScanParams = PartScanParams(),
                       seed: int = 0, out=None, progress: bool = True) -> tuple[PartDatabase, dict]:
    """The part database of ``db``: built once (:func:`build_part_database`), then cached as
    ``parts-<key>.npz`` + ``.json`` (the report) in the database cache directory. ``geom``: the
    true geometry of ``db``'s objects; None builds it only if the part database must be built."""
    import json
    from pathlib import Path
    from ..objects.database import database_from_arrays, default_cache_dir
    out = Path(out) if out is not None else default_cache_dir()
    key = part_database_key(db, profile, params, seed)
    npz, js = out / f"parts-{key}.npz", out / f"parts-{key}.json"
    if npz.exists() and js.exists():
        try:
            meta = json.loads(js.read_text())
            with np.load(npz) as z:
                a = {k: z[k] for k in z.files}
            extra = {k: a.pop(k) for k in ("part_object", "T_obj_part", "n_points")}
            pdb = database_from_arrays(a, meta["names"], db.params, {"kind": "parts"})
            return PartDatabase(pdb, jnp.asarray(extra["part_object"]), jnp.asarray(extra["T_obj_part"]),
                                tuple(db.names), jnp.asarray(extra["n_points"])), meta["report"]
        except Exception as e:          # damaged: set it aside (nothing is deleted) and build again
            for f in (npz, js):
                os.replace(f, f.with_name(f.name + ".damaged"))
            log.warning("part database cache %s cannot be read (%s: %s); moved it to %s.damaged and "
                        "building it again", npz, type(e).__name__, e, npz.name)
    check_writable_dir(out, "the database cache folder ($TACTILE_JAX_CACHE, or --out)")
    if progress:
        print(f"building the part database of {len(db.names)} objects ({params.n_steps} scan steps each) ...",
              flush=True)
    if geom is None:
        from ..sensing.world import true_geometry_from_database
        geom = true_geometry_from_database(db)
    part_db, report = build_part_database(jax.random.key(seed), db, geom, profile, params)
    out.mkdir(parents=True, exist_ok=True)
    p = part_db.parts
    arrays = _database_arrays(p)
    arrays.update(part_object=np.asarray(part_db.part_object), T_obj_part=np.asarray(part_db.T_obj_part),
                  n_points=np.asarray(part_db.n_points))
    write_atomic(npz, lambda f: np.savez_compressed(f, **arrays))
    report = dict(report, n_parts=part_db.n_parts)
    write_json_atomic(js, {"names": list(p.names), "report": report})
    return part_db, report
