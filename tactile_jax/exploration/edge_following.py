"""Edge following with one high-resolution tactile pad (§5.1.2), one run at a time.

As in the paper's simulation (§6.2.1), the sensor is one pad (27 × 12 sensels, 6 × 3 cm) whose
pose a low-level controller sets. Each step:

1. **Press** the pad along its normal from a stand-off until its deepest sensel is compressed by
   ``stop_compression``. The pad moves along the direction of its own rays, so one exact ray cast
   from the stand-off gives both the stop distance and the whole compression image.
2. **Align** (``align_iters`` times): fit a plane to the pad's contact points and rotate the pad
   about its two in-plane axes onto it, then press again ("rotated about two fixed orthogonal axes
   lying in the plane of the sensor for maximizing contact").
3. **Read** the image (signal and noise of the profile), eq. 1-2 contact points, eq. 3 with the
   measured pad pose; **detect edges** (:mod:`tactile_jax.sensing.edges`).
4. **Merge** the new edge points into the cumulative edges: a new edge joins every cumulative edge
   it comes within ``merge_dist`` of (several are combined into one label).
5. **End points**: each image's edge end points (mask filters) are kept with a 3-D direction. An
   end point is explored once a later image with contact has covered the place ``probe_ahead``
   beyond it: that image either continued the edge or showed that it ends there.
6. **Move**: the next direction is that of the open end point closest to the sensor, the
   currently followed edge first; the pad is displaced by ``step`` along it (re-centred on the
   edge line, its long axis turned along it). With no open end point the pad stays (``done``).
   Lost contact is regained as in the paper: the next press backs off along the line to the
   centroid of the contact cloud, translates, re-approaches that centroid, then aligns.

State frames: everything is in the world frame; the pad frame has z along the sensel rays (towards
the object) and x along its 27-sensel rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..config import param_tree
from ..geometry.raycast import Triangles, ray_cast
from ..geometry.se3 import frame_from_z
from ..geometry.vec import sq_distances
from ..sensing.gripper import PAD_324, PadSpec
from ..sensing.sensor_model import SensorProfile, contact_points_pad, signal
from ..sensing.world import TrueGeometry
from ..sensing.edges import EdgeParams, PadEdges, pad_edges, pad_pitch


@param_tree
@dataclass(frozen=True)
class FollowParams:
    """Edge-following settings (a parameter pytree: reals traced under jit, counts and capacities
    static). Lengths in metres.

    step: the preset displacement per step. merge_dist: a new edge point this close to a
    cumulative edge joins it. dedupe: a new edge point this close to a stored one is not stored
    again. standoff: how far back along its normal the pad starts each press; travel: the
    longest press. probe_ahead: how far beyond an end point an image must have looked to call it
    explored; margin: how far inside the pad's border that place must be.
    capacity: cumulative edge-point slots; max_ends: end-point slots; max_labels: edge labels.
    align_iters: plane fits per step. regain_back: how far the pad backs off when contact is lost.
    ahead_angle: an open end within this angle (rad) of the last move continues it (see
    :func:`next_direction`).
    free_sensels, free_depths: the free space of each press (:func:`swept_free_points`): this
    many random sensels, each at this many places along the path its foam front swept.
    """

    step: float = 0.01
    merge_dist: float = 0.004
    dedupe: float = 0.001
    standoff: float = 0.02
    travel: float = 0.08
    stop_compression: float = 0.0025
    probe_ahead: float = 0.005
    margin: float = 0.002
    capacity: int = 2048
    max_ends: int = 128
    max_labels: int = 32
    align_iters: int = 2
    regain_back: float = 0.03
    ahead_angle: float = 1.0471975511965976
    free_sensels: int = 32
    free_depths: int = 2
    edge: EdgeParams = field(default_factory=EdgeParams)


class PadPress(NamedTuple):
    """One press of the pad (world frame, true pose).

    R, t: (3, 3), (3,) pad pose at the stop; contact: () whether the surface was reached;
    compression: (n,) foam compression of each sensel (m). The press's sweep: the foam's front
    passed from ``back`` behind its uncompressed place at the stop (pad z) to ``ahead`` beyond it
    (−``stop_compression`` with contact, where the deepest sensel's front met the surface; the
    rest of the travel without), through space that ``clear`` says was free (a
    contact reached from outside, or nothing hit within the travel; False where the pad started
    inside the object).
    """

    R: jax.Array
    t: jax.Array
    contact: jax.Array
    compression: jax.Array
    back: jax.Array
    ahead: jax.Array
    clear: jax.Array


def _sensels(pad: PadSpec) -> jax.Array:
    xy = jnp.asarray(pad.sensel_xy(), jnp.float32)
    return jnp.concatenate([xy, jnp.zeros((xy.shape[0], 1))], -1)


def press(geom: TrueGeometry, obj: jax.Array, T_world_obj: jax.Array, R: jax.Array, t: jax.Array,
          pad: PadSpec, params: FollowParams, standoff=None, travel=None) -> PadPress:
    """Press the pad (pose R, t in the world) along its z from ``standoff`` behind t, for at most
    ``travel`` (both default to ``params``; they may be traced).

    Exact: every sensel ray is cast against all of the object's triangles once; moving the pad by d
    along z shortens every hit distance by d, so the stop is d* = min_j t_j − (foam − stop) and the
    compression image c_j = clip(foam − t_j + d*, 0, foam).
    """
    foam = pad.foam
    R_o, p_o = T_world_obj[:3, :3], T_world_obj[:3, 3]
    tris = Triangles(*(a[obj] for a in geom.tris))
    standoff = params.standoff if standoff is None else standoff
    travel = params.travel if travel is None else travel
    start = t - standoff * R[:, 2]
    base_w = _sensels(pad) @ R.T + start
    base_o = (base_w - p_o) @ R_o
    dir_o = R_o.T @ R[:, 2]
    # the direction is passed per ray: with one shared (unbatched) direction, XLA's CPU backend
    # compiled this vmap to wrong hit distances on a 5120-triangle sphere (eager was right)
    dirs = jnp.broadcast_to(dir_o, base_o.shape)
    th, _ = jax.vmap(lambda o, dv: ray_cast(tris, o, dv))(base_o, dirs)
    # a finite sentinel, not inf: comparisons with inf are not reliable in every compiled form on
    # the CPU backend (see geometry.raycast)
    far = 1e3
    th = jnp.where(th < far, th, far)
    t_min = jnp.min(th)
    d = t_min - (foam - params.stop_compression)
    contact = (t_min < far) & (d <= travel) & (d >= 0.0)
    clear = contact | (t_min >= far) | (d > travel)
    d = jnp.where(contact, d, standoff)
    comp = jnp.where(contact, jnp.clip(foam - th + d, 0.0, foam), 0.0)
    back = jnp.asarray(d, jnp.float32)
    # with contact the deepest sensel's front met the surface ``stop_compression`` short of the
    # uncompressed foam's place, so the sweep is known free up to there
    ahead = jnp.where(contact, -params.stop_compression, travel - standoff).astype(jnp.float32)
    return PadPress(R, start + d * R[:, 2], contact, comp, back, ahead, clear)


def _rotate_onto(R: jax.Array, n: jax.Array) -> jax.Array:
    """R turned by the smallest rotation that takes its z axis onto unit n (Rodrigues)."""
    z = R[:, 2]
    v = jnp.cross(z, n)
    c = jnp.clip(jnp.dot(z, n), -1.0, 1.0)
    s2 = jnp.sum(v * v)
    K = jnp.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    Rot = jnp.eye(3) + K + K @ K * (1.0 / (1.0 + jnp.where(c > -0.999, c, 1.0)))
    Rot = jnp.where((c > -0.999) & (s2 > 1e-14), Rot, jnp.eye(3))
    return Rot @ R


def _plane_normal(p: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Least-squares plane normal of the masked points (unit, sign free) and whether it is defined."""
    w = mask.astype(p.dtype)
    n = jnp.sum(w)
    mu = jnp.sum(p * w[:, None], 0) / jnp.maximum(n, 1.0)
    q = (p - mu) * w[:, None]
    C = q.T @ q / jnp.maximum(n, 1.0)
    vals, vecs = jnp.linalg.eigh(C)
    # a line of points has no plane: ask for two spread directions
    ok = (n >= 6) & (vals[1] > 1e-7)
    return vecs[:, 0], ok


def press_aligned(geom, obj, T_world_obj, R, t, pad: PadSpec, params: FollowParams, standoff=None,
                  travel=None) -> PadPress:
    """Press (from ``standoff``, at most ``travel``), then (``align_iters`` times) turn the pad onto
    the fitted plane of its contact and press again (from ``params.standoff``)."""
    sensels = _sensels(pad)

    def body(pr, _):
        pts = (sensels.at[:, 2].set(pad.foam - pr.compression)) @ pr.R.T + pr.t
        n, ok = _plane_normal(pts, pr.compression > 0)
        n = jnp.where(jnp.dot(n, pr.R[:, 2]) < 0, -n, n)         # keep facing the object
        R2 = jnp.where(ok & pr.contact, _rotate_onto(pr.R, n), pr.R)
        pr2 = press(geom, obj, T_world_obj, R2, pr.t, pad, params)
        return jax.tree.map(lambda a, b: jnp.where(pr2.contact, a, b), pr2, pr), None

    pr = press(geom, obj, T_world_obj, R, t, pad, params, standoff, travel)
    pr, _ = jax.lax.scan(body, pr, None, length=params.align_iters)
    return pr


def swept_free_points(key: jax.Array, pr: PadPress, R_meas: jax.Array, t_meas: jax.Array, pad: PadSpec,
                      n_sensels: int, n_depths: int):
    """Free space of one press (an addition to the paper, whose edge following keeps none): the
    foam's front moved along the pad's z through space with no surface in it, or the press would
    have stopped there. For ``n_sensels`` random sensels (static), ``n_depths`` points each (static),
    evenly spaced along the path the sensel's front swept (``pr.back`` behind its place at the
    stop to ``pr.ahead`` beyond, :class:`PadPress`), placed by the measured pad pose
    (R_meas, t_meas). A press from inside the object (``pr.clear`` False) gives none.
    Returns (K, 3) world points and their mask (K,), K = n_sensels · n_depths."""
    xy = jnp.asarray(pad.sensel_xy(), jnp.float32)
    pick = jax.random.choice(key, xy.shape[0], (min(n_sensels, xy.shape[0]),), replace=False)
    frac = (jnp.arange(n_depths, dtype=jnp.float32) + 0.5) / n_depths
    v = -pr.back + (pr.back + pr.ahead) * frac                                       # (L,) along z
    p = jnp.concatenate([jnp.repeat(xy[pick], n_depths, 0),
                         jnp.tile(pad.foam + v, pick.shape[0])[:, None]], -1)         # pad frame
    return p @ R_meas.T + t_meas, jnp.full(p.shape[0], pr.clear & (pr.back + pr.ahead > 0))


class EdgeState(NamedTuple):
    """Cumulative edges and the sensor of one edge-following run (world frame).

    points: (C, 3) cumulative edge points; label: (C,) int32 edge label (-1: empty slot).
    ends: (M, 3) end points; end_dir: (M, 3) unit outward directions; end_label: (M,) int32
    (-1: empty); end_open: (M,) bool, not yet explored.
    n_labels: () labels used so far; current: () label being followed (-1: none).
    R, t: (3, 3), (3,) the pad pose commanded for the next press.
    centroid_sum, n_contacts: running sum and count of contact points (for regaining contact).
    heading: (3,) the direction of the last move (at first the pad's x axis).
    standoff, travel: () the next press's start-back distance and longest travel (longer after a
      lost contact or a jump). regaining: () the next press regains a lost contact.
    done: () True once no open end point remains (after at least one edge).
    """

    points: jax.Array
    label: jax.Array
    ends: jax.Array
    end_dir: jax.Array
    end_label: jax.Array
    end_open: jax.Array
    n_labels: jax.Array
    current: jax.Array
    R: jax.Array
    t: jax.Array
    centroid_sum: jax.Array
    n_contacts: jax.Array
    heading: jax.Array
    standoff: jax.Array
    travel: jax.Array
    regaining: jax.Array
    done: jax.Array


class FollowInfo(NamedTuple):
    """What one step saw: the press, the image's edges and contacts, and the move chosen; free
    (K, 3) world and free_mask (K,): the press's swept free space (:func:`swept_free_points`),
    placed by the measured pad pose as the contacts are."""

    contact: jax.Array
    R: jax.Array
    t: jax.Array
    image: jax.Array
    edges: PadEdges
    contacts: jax.Array
    contact_mask: jax.Array
    direction: jax.Array
    regained: jax.Array
    free: jax.Array
    free_mask: jax.Array


def init_follow(R_world_pad: jax.Array, t_world_pad: jax.Array, params: FollowParams) -> EdgeState:
    """Empty cumulative edges with the pad commanded at (R, t): z towards the surface."""
    C, M = params.capacity, params.max_ends
    return EdgeState(jnp.zeros((C, 3)), jnp.full(C, -1, jnp.int32), jnp.zeros((M, 3)), jnp.zeros((M, 3)),
                     jnp.full(M, -1, jnp.int32), jnp.zeros(M, bool), jnp.int32(0), jnp.int32(-1),
                     jnp.asarray(R_world_pad, jnp.float32), jnp.asarray(t_world_pad, jnp.float32),
                     jnp.zeros(3), jnp.float32(0.0), jnp.asarray(R_world_pad, jnp.float32)[:, 0],
                     jnp.float32(params.standoff), jnp.float32(params.travel), jnp.array(False),
                     jnp.array(False))


def _append(buf: jax.Array, new: jax.Array, take: jax.Array, free: jax.Array):
    """Write the ``take`` rows of ``new`` into the first free slots of ``buf`` (fixed shapes)."""
    cap = buf.shape[0]
    free_idx = jnp.nonzero(free, size=cap, fill_value=cap)[0]
    rank = jnp.cumsum(take) - 1
    dest = jnp.where(take, free_idx[jnp.clip(rank, 0, cap - 1)], cap)
    return dest


def merge_edges(state: EdgeState, e: PadEdges, params: FollowParams) -> tuple[EdgeState, jax.Array]:
    """Merge one image's edge points and end points into the cumulative edges (§5.1.2).

    Returns the new state and the label the image's edge got (-1 if it had none).
    """
    L = params.max_labels
    stored = state.label >= 0
    d = jnp.sqrt(sq_distances(e.points, state.points))                               # (n, C)
    near = (d < params.merge_dist) & e.mask[:, None] & stored[None]
    touched = jnp.zeros(L, bool).at[jnp.where(near, state.label[None], L)].set(True, mode="drop")
    has_new = jnp.any(e.mask)
    first_touched = jnp.argmax(touched)
    fresh = jnp.minimum(state.n_labels, L - 1)
    lab = jnp.where(jnp.any(touched), first_touched, fresh).astype(jnp.int32)
    lab = jnp.where(has_new, lab, -1)
    relabel = lambda l: jnp.where((l >= 0) & touched[jnp.clip(l, 0, L - 1)], lab, l)
    label = relabel(state.label)
    end_label = relabel(state.end_label)
    n_labels = state.n_labels + (has_new & ~jnp.any(touched)).astype(jnp.int32)
    # store points not already within ``dedupe`` of a stored one
    dup = jnp.any((d < params.dedupe) & stored[None], axis=1)
    take = e.mask & ~dup
    dest = _append(state.points, e.points, take, ~stored)
    points = state.points.at[dest].set(e.points, mode="drop")
    label = label.at[dest].set(lab, mode="drop")
    # new end points, in empty slots or in those of ends already explored: nothing reads a closed
    # end again, and without reuse a long scan fills the max_ends slots (128 after about 60
    # steps on a cube) and drops every later image's ends, so it only jumps from then on
    dest_e = _append(state.ends, e.ends, e.end_mask, (state.end_label < 0) | ~state.end_open)
    ends = state.ends.at[dest_e].set(e.ends, mode="drop")
    end_dir = state.end_dir.at[dest_e].set(e.end_dir, mode="drop")
    end_open = state.end_open.at[dest_e].set(True, mode="drop")
    end_label = end_label.at[dest_e].set(lab, mode="drop")
    return state._replace(points=points, label=label, ends=ends, end_dir=end_dir, end_label=end_label,
                          end_open=end_open, n_labels=n_labels), lab


def explored_ends(state: EdgeState, R: jax.Array, t: jax.Array, contact: jax.Array, pad: PadSpec,
                  params: FollowParams) -> jax.Array:
    """(M,) open flags after an image at pad pose (R, t).

    An end point is explored when the place ``probe_ahead`` beyond it lies inside this pad's
    footprint (``margin`` in from the border) with contact, or already has a cumulative edge point
    within ``merge_dist``.
    """
    probe = state.ends + params.probe_ahead * state.end_dir
    loc = (probe - t) @ R                                                      # pad frame
    inside = ((jnp.abs(loc[:, 0]) <= pad.size_x / 2 - params.margin)
              & (jnp.abs(loc[:, 1]) <= pad.size_y / 2 - params.margin)
              & (jnp.abs(loc[:, 2] - pad.foam) <= pad.foam + params.merge_dist))
    # ... or where the cumulative edge already continues (an earlier image reached past it)
    d = jnp.sqrt(sq_distances(probe, state.points))
    known = jnp.any((d < params.merge_dist) & (state.label[None] >= 0), axis=1)
    return state.end_open & (state.end_label >= 0) & ~(inside & contact) & ~known


def next_direction(state: EdgeState, t: jax.Array, params: FollowParams):
    """The open end point to follow: the closest, on the current edge if it has one open (§5.1.2).

    One more tie-break than the paper states: among the current edge's open ends, those that
    continue the last move (within ``ahead_angle``) come first. Where an image shows an edge
    turning (an L at a box's corner), the short arm's end is always nearer to the pad's centre
    than the long arm's, and the nearest-end rule alone would turn back and forth at every corner.

    Returns (index, found).
    """
    ok = state.end_open & (state.end_label >= 0)
    dist = jnp.linalg.norm(state.ends - t, axis=-1)
    on_current = ok & (state.end_label == state.current)
    pool = jnp.where(jnp.any(on_current), on_current, ok)
    ahead = pool & (state.end_dir @ state.heading > jnp.cos(params.ahead_angle))
    pool = jnp.where(jnp.any(ahead), ahead, pool)
    i = jnp.argmin(jnp.where(pool, dist, 1e9))
    return i, jnp.any(ok)


def follow_step(key: jax.Array, state: EdgeState, geom: TrueGeometry, obj: jax.Array,
                T_world_obj: jax.Array, profile: SensorProfile, params: FollowParams,
                pad: PadSpec = PAD_324) -> tuple[EdgeState, FollowInfo]:
    """One edge-following step (press, align, read, detect, merge, choose and move)."""
    k_read, k_model, k_pose_r, k_pose_t = jax.random.split(key, 4)
    k_free = jax.random.fold_in(key, 4)             # its own key: the other draws stay as they were
    pr = press_aligned(geom, obj, T_world_obj, state.R, state.t, pad, params, state.standoff, state.travel)
    regain = state.regaining & pr.contact

    # read the image (Fig. 5 signal, noise), eq. 1-2, eq. 3 with the measured pad pose
    e = signal(pr.compression, profile, pad.foam)
    e = jnp.where(pr.compression > 0, e, 0.0)
    e = jnp.maximum(e + profile.signal_noise * profile.gain * jax.random.normal(k_read, e.shape), 0.0)
    e = jnp.where(pr.contact, e, 0.0)
    p_pad, valid = contact_points_pad(k_model, e, jnp.asarray(pad.sensel_xy(), jnp.float32), profile, pad.foam)
    w = profile.eef_sigma_rot * jax.random.normal(k_pose_r, (3,))
    K = jnp.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    R_meas = (jnp.eye(3) + K) @ pr.R                                  # small-angle pose error
    t_meas = pr.t + profile.eef_sigma_pos * jax.random.normal(k_pose_t, (3,))
    contacts = p_pad @ R_meas.T + t_meas
    img = e.reshape(pad.rows, pad.cols)
    edges = pad_edges(img, p_pad, valid, R_meas, t_meas,
                      pad_pitch(pad.rows, pad.cols, pad.size_x, pad.size_y), profile.gain, params.edge)

    # cumulative edges, end points, next direction
    st, lab = merge_edges(state, edges, params)
    st = st._replace(end_open=explored_ends(st, R_meas, t_meas, pr.contact, pad, params))
    # the image's own new ends were just added as open; those with the probe inside stay closed
    current = jnp.where(lab >= 0, lab, st.current)
    st = st._replace(current=current)
    i, found = next_direction(st, t_meas, params)
    d = st.end_dir[i]
    d = d - jnp.dot(d, pr.R[:, 2]) * pr.R[:, 2]                       # in the pad plane
    d = d / jnp.maximum(jnp.linalg.norm(d), 1e-9)
    e_pt = st.ends[i]
    rel = e_pt - pr.t
    lateral = rel - jnp.dot(rel, d) * d
    lateral = lateral - jnp.dot(lateral, pr.R[:, 2]) * pr.R[:, 2]
    t_next = pr.t + lateral + params.step * d
    R_next = frame_from_z(pr.R[:, 2], d)
    move = found
    R_next, t_next = jnp.where(move, R_next, pr.R), jnp.where(move, t_next, pr.t)
    # contact lost: the next press backs off from the cloud's centroid along the line through it,
    # translates, and re-approaches the centroid (the paper's regain; aligned as every press)
    centroid = state.centroid_sum / jnp.maximum(state.n_contacts, 1.0)
    to_c = centroid - state.t
    dist_c = jnp.linalg.norm(to_c)
    z_re = to_c / jnp.maximum(dist_c, 1e-9)
    lost = ~pr.contact & (state.n_contacts > 0)
    R_next = jnp.where(lost, frame_from_z(z_re, state.R[:, 0]), R_next)
    t_next = jnp.where(lost, state.t + state.heading * params.step, t_next)
    standoff = jnp.where(lost, params.regain_back, params.standoff)
    travel = jnp.where(lost, params.regain_back + dist_c, params.travel)
    n_new = jnp.sum(valid)
    st = st._replace(
        R=R_next, t=t_next, standoff=standoff, travel=travel, regaining=lost,
        current=jnp.where(found, st.end_label[i], st.current),
        centroid_sum=st.centroid_sum + jnp.sum(jnp.where(valid[:, None], contacts, 0.0), 0),
        n_contacts=st.n_contacts + n_new.astype(jnp.float32),
        heading=jnp.where(found, d, st.heading),
        done=st.done | (~found & (st.n_labels > 0)))
    free, free_mask = swept_free_points(k_free, pr, R_meas, t_meas, pad, params.free_sensels, params.free_depths)
    info = FollowInfo(pr.contact, pr.R, pr.t, img, edges, contacts, valid, jnp.where(found, d, 0.0), regain,
                      free, free_mask)
    return st, info


def follow_edges(key: jax.Array, geom: TrueGeometry, obj: jax.Array, T_world_obj: jax.Array,
                 R_world_pad: jax.Array, t_world_pad: jax.Array, profile: SensorProfile, n_steps: int,
                 params: FollowParams = FollowParams(), pad: PadSpec = PAD_324):
    """``n_steps`` edge-following steps from a commanded pad pose, as one ``lax.scan``.

    Returns the final :class:`EdgeState` and the stacked :class:`FollowInfo` (leading axis: steps).
    """
    keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(n_steps))
    st0 = init_follow(R_world_pad, t_world_pad, params)
    return jax.lax.scan(lambda s, k: follow_step(k, s, geom, obj, T_world_obj, profile, params, pad), st0, keys)
