"""Autonomous exploration by edge following with cone jumps (§5.2): the part-database scan and
the jump policy of recognition-by-parts runs.

An object is explored with the simulated 324-sensel pad: edge following
(:mod:`.edge_following`) while a cumulative edge has open end points, and a jump by the widest
unexplored cone (§4.1.3, :func:`~tactile_jax.exploration.cone.cone_target`) of the contact cloud
once none is left (or contact is lost). A recognition run may jump instead to the recognised
object's least explored part (:func:`part_jump`), or to where the two best whole-object
hypotheses disagree (:func:`disagreement_jump`). The scan is one ``lax.scan`` per object,
vmapped over objects; :func:`scan_database` turns the scans into the parts of a
:class:`~tactile_jax.objects.parts.PartDatabase`, and :func:`load_part_database` caches it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..config import check_number, param_tree
from ..geometry.distance_field import DistanceField, field_distance
from ..geometry.se3 import frame_from_z, inverse, transform
from ..geometry.vec import sq_distances
from ..files import check_writable_dir
from ..objects.database import default_cache_dir
from ..objects.parts import (PartDatabase, assemble_part_database, part_database_key, parts_from_scan,
                             read_part_database, write_part_database)
from ..sensing.edge_segments import EdgeSplitParams, split_at_corners
from ..sensing.fusion import ContactCloud, add_points, empty_cloud
from ..sensing.gripper import PAD_324, PadSpec
from ..sensing.sensor_model import SensorProfile
from ..sensing.world import TrueGeometry
from .cone import cone_directions, cone_target
from .edge_following import EdgeState, FollowParams, follow_step, init_follow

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
    follow: edge following; the scan keeps 4,096 edge points (a run, 2,048): with the jumps
      below, half of edges20's objects filled 2,048 in 300 steps and dropped every later point.
    split: how cumulative edges are split at corners into the edges of parts
      (:mod:`tactile_jax.sensing.edge_segments`); a recognition run splits its own edges the same way.
    max_sweeps, sweep_step: a press that touched but saw no edge in its image (a face, after a
      jump) is followed by up to ``max_sweeps`` presses each ``sweep_step`` further along the
      pad's short axis, before the next jump (:func:`sweep_instead`; 0 sweeps: the paper's jump
      at once). The paper jumps whenever no open end point is left; with the widest-cone jump
      aimed at the least explored direction, which on a box is a face's middle, nearly every
      jump of a long scan then landed on a face and jumped again (a 6 cm cube: 283 of 300 scan
      steps were jumps, and 0.35 of its edges were found).
    jump_tie: a cone jump's axis is drawn among the cones within this angle (rad) of the widest
      (:func:`~tactile_jax.exploration.cone.widest_cone`). The widest alone sent a 6 cm cube's
      scan back to the one face it had explored at every jump after its 17th step: the cloud
      was that face, whose two sides are equally wide cones.
    """

    n_steps: int = 300
    surface_radius: float = 0.012
    min_edge_points: int = 12
    s_obj_max: float = 0.2
    n_directions: int = 256
    cloud_res: float = 0.004
    cloud_capacity: int = 4096
    follow: FollowParams = field(default_factory=lambda: FollowParams(capacity=4096))
    split: EdgeSplitParams = field(default_factory=EdgeSplitParams)
    max_sweeps: int = 3
    sweep_step: float = 0.02
    jump_tie: float = 0.1

    def __post_init__(self):
        check_number("db.parts.max_sweeps", self.max_sweeps, lo=0, why="0 jumps at once, as the paper does")
        check_number("db.parts.sweep_step", self.sweep_step, lo=0, lo_open=True,
                     why="a sweep of 0 presses the same place again")
        check_number("db.parts.jump_tie", self.jump_tie, lo=0,
                     why="a negative tolerance leaves no cone to draw; 0 takes only exact ties")


class ScanState(NamedTuple):
    """edges: the cumulative edges and the pad; cloud: the contact cloud; n_jumps: () jumps so
    far; sweeps: () presses in a row that swept a face for an edge (:func:`sweep_instead`)."""

    edges: EdgeState
    cloud: ContactCloud
    n_jumps: jax.Array
    sweeps: jax.Array


class ScanInfo(NamedTuple):
    contact: jax.Array
    jumped: jax.Array
    n_edge_points: jax.Array


def jump_pose(key, st: EdgeState, cloud: ContactCloud, T_world_obj, directions, params: PartScanParams):
    """The pad pose of a widest-unexplored-cone jump: ``s_obj_max`` out along the cone's axis,
    facing the cloud's centroid (the next press travels up to ``2 s_obj_max``). With an empty
    cloud the axis is random."""
    axis, vertex = cone_target(key, cloud, directions, T_world_obj[:3, 3], params.jump_tie)
    return frame_from_z(-axis, st.R[:, 0]), vertex + params.s_obj_max * axis


def needs_jump(prev: EdgeState, st: EdgeState, contact: jax.Array) -> jax.Array:
    """A cone (or part) jump is due: the press touched and no open end point is left, or it
    found no contact and there is nothing to regain from (no contact yet, or a regain failed)."""
    open_left = jnp.any(st.end_open & (st.end_label >= 0))
    return (~open_left & contact) | (~contact & (prev.regaining | ~st.regaining))


def sweep_instead(jump: jax.Array, contact: jax.Array, image_edge: jax.Array, sweeps: jax.Array,
                  st: EdgeState, params: PartScanParams):
    """Sweep a face for an edge instead of jumping: where a jump is due although the press
    touched (no open end point is left) and its image showed no edge, and fewer than
    ``params.max_sweeps`` sweeps came in a row, the next press keeps the pad's orientation and
    starts ``params.sweep_step`` further along its short (y) axis, so that it comes to straddle
    the face's border. Returns (st, jump, sweeps): the commanded press, whether a jump is still
    due, and the sweeps in a row after this step (0 once one did not sweep)."""
    sweep = jump & contact & ~image_edge & (sweeps < params.max_sweeps)
    t = st.t + params.sweep_step * st.R[:, 1]
    return st._replace(t=jnp.where(sweep, t, st.t)), jump & ~sweep, jnp.where(sweep, sweeps + 1, 0)


def command_jump(st: EdgeState, jump: jax.Array, R: jax.Array, t: jax.Array, s_obj_max: float) -> EdgeState:
    """Where ``jump``: the next press starts at pose (R, t) with no stand-off and travels up to
    ``2 s_obj_max``; no edge is being followed."""
    return st._replace(R=jnp.where(jump, R, st.R), t=jnp.where(jump, t, st.t),
                       current=jnp.where(jump, -1, st.current),
                       heading=jnp.where(jump, R[:, 0], st.heading),
                       standoff=jnp.where(jump, 0.0, st.standoff),
                       travel=jnp.where(jump, 2.0 * s_obj_max, st.travel),
                       regaining=st.regaining & ~jump, done=jnp.where(jump, False, st.done))


def part_jump(key, st: EdgeState, cloud: ContactCloud, T_world_obj, directions, params: PartScanParams,
              hyp_obj: jax.Array, T_world_hyp: jax.Array, part_object: jax.Array, T_obj_part: jax.Array,
              min_gap: jax.Array, enabled: jax.Array):
    """The pad pose of the next jump of a recognition-by-parts run (the feedback of Fig. 10): if
    ``enabled`` and the hypothesis (object ``hyp_obj`` at ``T_world_hyp``) has a part whose centre
    lies farther than ``min_gap`` from every contact, half ``s_obj_max`` out from that part's
    centre (the farthest such part), facing it along the line from the object's centre; else the
    widest-cone jump (:func:`jump_pose`). ``part_object``, ``T_obj_part``: the part database's
    object index and pose of every part."""
    centres = jnp.einsum("ij,pjk->pik", T_world_hyp, T_obj_part)[:, :3, 3]                  # (P, 3)
    d_c = jnp.sqrt(jnp.min(jnp.where(cloud.mask[None], sq_distances(centres, cloud.points),
                                     1e6), axis=1))
    mine = (part_object == hyp_obj) & (hyp_obj >= 0)
    far = jnp.where(mine, d_c, -1.0)
    q = jnp.argmax(far)
    use_part = enabled & (far[q] > min_gap)
    out = centres[q] - T_world_hyp[:3, 3]
    out = out / jnp.maximum(jnp.linalg.norm(out), 1e-6)
    R_c, t_c = jump_pose(key, st, cloud, T_world_obj, directions, params)
    R_p, t_p = frame_from_z(-out, st.R[:, 0]), centres[q] + 0.5 * params.s_obj_max * out
    return jnp.where(use_part, R_p, R_c), jnp.where(use_part, t_p, t_c)


def finish_jump(cloud: ContactCloud, part_coarse_points: jax.Array, part_coarse_mask: jax.Array,
                T_world_part: jax.Array, T_part_obj: jax.Array, min_gap: jax.Array, s_obj_max: jax.Array,
                heading: jax.Array):
    """Where to press next to finish a part (§5: exploration "directed to explore a part until it
    is successfully recognized"): the point of the matched part (its coarse cloud, placed at
    ``T_world_part``) farthest from every contact; the pad half ``s_obj_max`` out from it along
    the line from the part's object centre (``T_world_part @ T_part_obj``), facing it, its x
    axis near ``heading``.

    Returns (use, R, t): ``use`` is False when every point of the part lies within ``min_gap``
    of a contact (nothing of it is left to explore) or the cloud is empty.
    """
    p_world = part_coarse_points @ T_world_part[:3, :3].T + T_world_part[:3, 3]            # (K, 3)
    d2 = sq_distances(p_world, cloud.points)
    d = jnp.sqrt(jnp.min(jnp.where(cloud.mask[None], d2, jnp.inf), axis=1))                 # (K,)
    d = jnp.where(part_coarse_mask & jnp.isfinite(d), d, -1.0)
    k = jnp.argmax(d)
    use = d[k] > min_gap
    R, t = _press_at(p_world[k], (T_world_part @ T_part_obj)[:3, 3], s_obj_max, heading)
    return use, R, t


def _press_at(p_world: jax.Array, centre: jax.Array, s_obj_max, heading: jax.Array):
    """The pad pose (R, t) of a press at point p_world: half ``s_obj_max`` out from it along the
    line from its object's centre, facing it, its x axis near ``heading``."""
    out = p_world - centre
    n = jnp.sqrt(jnp.sum(out ** 2))
    out = jnp.where(n > 1e-6, out / jnp.where(n > 1e-6, n, 1.0), jnp.array([0.0, 0.0, 1.0]))
    return frame_from_z(-out, heading), p_world + 0.5 * s_obj_max * out


def disagreement_jump(score: jax.Array, T_world_obj: jax.Array, coarse_points: jax.Array, coarse_mask: jax.Array,
                      field: DistanceField, cloud: ContactCloud, min_gap, min_disagreement, s_obj_max,
                      heading: jax.Array):
    """Where the two best whole-object hypotheses disagree most (an addition to the paper; the
    feedback of Fig. 10 with two hypotheses instead of one): of object a's database points
    placed at a's pose and object b's at b's, the point farthest from the other object's surface
    (its distance field), among those farther than ``min_gap`` from every contact; the pad
    half ``s_obj_max`` out from it along the line from its object's centre, facing it.

    A press there touches where one hypothesis says surface and the other says none (or a
    surface ``d`` away), so its contact or its free space tells the two apart; the jump of
    :func:`part_jump` goes to the best hypothesis's least explored part, which may be where the
    second best agrees with it. score (O,): each object's verification score (−inf: not a
    hypothesis); T_world_obj (O, 4, 4) its pose; coarse_points (O, N, 3), coarse_mask (O, N),
    field: the whole objects' database clouds and distance fields (object frames).

    Returns (use, R, t): ``use`` is False when fewer than two objects have a finite score, or
    no unexplored point lies farther than ``min_disagreement`` from the other's surface."""
    s2, ab = jax.lax.top_k(score, 2)
    both = jnp.all(jnp.isfinite(s2))

    placed = lambda o: transform(T_world_obj[o], coarse_points[o])

    def distance_to(o, p_world):
        p_obj = transform(inverse(T_world_obj[o]), p_world)
        return jax.vmap(lambda q: field_distance(field, q, o))(p_obj)

    a, b = ab[0], ab[1]
    p_a, p_b = placed(a), placed(b)
    p = jnp.concatenate([p_a, p_b])
    d = jnp.concatenate([distance_to(b, p_a), distance_to(a, p_b)])
    d_c = jnp.sqrt(jnp.min(jnp.where(cloud.mask[None] > 0, sq_distances(p, cloud.points), 1e6), axis=1))
    valid = jnp.concatenate([coarse_mask[a], coarse_mask[b]]) & (d_c > min_gap) & jnp.isfinite(d)
    d = jnp.where(valid, d, -1.0)
    k = jnp.argmax(d)
    centre = jnp.where(k < p_a.shape[0], T_world_obj[a][:3, 3], T_world_obj[b][:3, 3])
    R, t = _press_at(p[k], centre, s_obj_max, heading)
    return both & (d[k] > min_disagreement), R, t


def scan_step(key, s: ScanState, geom, obj, T_world_obj, profile, directions, params: PartScanParams,
              pad: PadSpec = PAD_324):
    """One scan step: an edge-following step, then a cone jump is commanded if no open end point
    is left (or the press found no contact and nothing is known yet to regain from), unless the
    press saw a face and sweeps it instead (:func:`sweep_instead`)."""
    k_follow, k_jump = jax.random.split(key)
    st, info = follow_step(k_follow, s.edges, geom, obj, T_world_obj, profile, params.follow, pad)
    cloud = add_points(s.cloud, info.contacts, info.contact_mask, params.cloud_res)
    st, jump, sweeps = sweep_instead(needs_jump(s.edges, st, info.contact), info.contact,
                                     jnp.any(info.edges.mask), s.sweeps, st, params)
    R, t = jump_pose(k_jump, st, cloud, T_world_obj, directions, params)
    st = command_jump(st, jump, R, t, params.s_obj_max)
    n_pts = jnp.sum(st.label >= 0)
    return (ScanState(st, cloud, s.n_jumps + jump.astype(jnp.int32), sweeps),
            ScanInfo(info.contact, jump, n_pts))


def scan_by_edges(key: jax.Array, geom: TrueGeometry, obj: jax.Array, profile: SensorProfile,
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
    s0 = ScanState(st0, cloud0, jnp.int32(0), jnp.int32(0))
    keys = jax.vmap(lambda i: jax.random.fold_in(k_steps, i))(jnp.arange(params.n_steps))
    return jax.lax.scan(lambda s, k: scan_step(k, s, geom, obj, T, profile, directions, params, pad), s0, keys)


# ----------------------------------------------------------------------------- the part database
def build_part_database(key: jax.Array, db, geom: TrueGeometry, profile: SensorProfile,
                        params: PartScanParams = PartScanParams(), pad: PadSpec = PAD_324,
                        batch: int = 4) -> tuple[PartDatabase, dict]:
    """Scan every object of ``db`` (vmapped in batches of ``batch`` objects) and build its parts.

    Returns the :class:`PartDatabase` and a report: parts per object, jumps and edge points per
    object.
    """
    def scan_split(k, o):
        st, _ = scan_by_edges(k, geom, o, profile, params, pad)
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


def load_part_database(db, geom: TrueGeometry | None, profile: SensorProfile, params: PartScanParams = PartScanParams(),
                       seed: int = 0, out=None, progress: bool = True) -> tuple[PartDatabase, dict]:
    """The part database of ``db``: built once (:func:`build_part_database`), then cached as
    ``parts-<key>.npz`` + ``.json`` (the report) in the database cache directory
    (:func:`~tactile_jax.objects.parts.write_part_database`). ``geom``: the true geometry of
    ``db``'s objects; None builds it only if the part database must be built."""
    out = Path(out) if out is not None else default_cache_dir()
    key = part_database_key(db, profile, params, seed)
    cached = read_part_database(out, key, db)
    if cached is not None:
        return cached
    check_writable_dir(out, "the database cache folder ($TACTILE_JAX_CACHE, or --out)")
    if progress:
        print(f"building the part database of {len(db.names)} objects ({params.n_steps} scan steps each) ...",
              flush=True)
    if geom is None:
        from ..sensing.world import true_geometry_from_database
        geom = true_geometry_from_database(db)
    part_db, report = build_part_database(jax.random.key(seed), db, geom, profile, params)
    report = dict(report, n_parts=part_db.n_parts)
    write_part_database(out, key, part_db, report)
    return part_db, report
