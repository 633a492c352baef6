"""Contact physics of the gripper against an object's true geometry: the approach until first
contact, Close Fingers (§4.1.2) with the swept link boxes that give free space, and the foam
compression of every sensel by exact ray casting. What a sensel reports for a compression is the
sensor model, :mod:`.sensor_model`.

All functions handle one grasp; ``jax.vmap`` them over grasps.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry.raycast import Triangles, ray_cast
from ..geometry.se3 import inverse, transform
from ..geometry.vec import cross, dot, in_frame, xyz
from .fusion import box_samples
from .gripper import Gripper
from .world import TrueGeometry, sdf


class Grasp(NamedTuple):
    """Result of Close Fingers for one grasp (world frame unless stated).

    q: (6,) joint angles at contact or at the limits.
    closing: (3,) closing parameter s ∈ [0, 1] reached by each finger.
    stopped: (3,) bool, True where a finger stopped on contact (False: joint limit).
    compression: (6, n) foam compression of every sensel, metres (exact ray casting).
    pad_R, pad_t: (6, 3, 3), (6, 3) pad frames T_world_pad = T_world_eef · T_eef_pad(q).
    swept_R, swept_t: (S, 6, 3, 3), (S, 6, 3) link boxes along the closing motion.
    swept_mask: (S, 6) bool, True for samples the link actually passed through.
    cull_overflow: (6,) bool, True where a pad's triangle cull was not exact (see
      :func:`pad_compression`).
    link_cull_overflow: (3,) bool, True where a window of a finger's exact link sweep saw more
      candidate triangles than it tests; those samples give no free space (see
      :func:`close_fingers`).
    """

    q: jax.Array
    closing: jax.Array
    stopped: jax.Array
    compression: jax.Array
    pad_R: jax.Array
    pad_t: jax.Array
    swept_R: jax.Array
    swept_t: jax.Array
    swept_mask: jax.Array
    cull_overflow: jax.Array
    link_cull_overflow: jax.Array


def _pads_world(gripper: Gripper, T_world_eef: jax.Array, q: jax.Array):
    """Pad frames in the world at joint angles q: rotations (6, 3, 3) and origins (6, 3)."""
    pad_R, pad_t, _, _ = gripper.kinematics(q)
    return jnp.einsum("ij,ljk->lik", T_world_eef[:3, :3], pad_R), transform(T_world_eef, pad_t)


def closing_q(gripper: Gripper, s: jax.Array) -> jax.Array:
    """Joint angles (6,) of the coupled closing motion at per-finger parameters s (3,)."""
    lo = jnp.asarray(gripper.q_open, jnp.float32)
    hi = jnp.asarray(gripper.joint_range[:, 1], jnp.float32)
    return lo + jnp.repeat(s, 2) * (hi - lo)


def finger_penetration(gripper: Gripper, geom: TrueGeometry, obj, T_obj_eef, q) -> jax.Array:
    """(3,) deepest penetration (m, >= 0) of each finger's foam surface and link probes."""
    pad_R, pad_t, link_R, link_t = gripper.kinematics(q)
    foam_top = jnp.asarray(gripper.sensels_pad(), jnp.float32).at[:, 2].set(gripper.pad.foam)
    pts = jnp.einsum("lij,nj->lni", pad_R, foam_top) + pad_t[:, None]           # (6, n, 3) eef
    half = jnp.asarray(gripper.link_half_size, jnp.float32)
    probes = jnp.asarray(gripper.probes_link(), jnp.float32)
    lp = jnp.einsum("lij,lnj->lni", link_R, probes[None] * half[:, None]) + link_t[:, None]
    allp = jnp.concatenate([pts, lp], 1)                                          # (6, n+P, 3)
    p_obj = transform(T_obj_eef, allp.reshape(-1, 3))
    d = jax.vmap(lambda p: sdf(geom, obj, p))(p_obj).reshape(6, -1)
    pen = jnp.max(jnp.maximum(-d, 0.0), axis=1)                                   # (6,)
    return jnp.maximum(pen[0::2], pen[1::2])


def _bisect(deep_at, lo: jax.Array, hi: jax.Array, n: int, active: jax.Array | None = None):
    """Shrink [lo, hi] ``n`` times around where ``deep_at`` turns True; ``lo`` stays short of it.

    ``deep_at`` maps a parameter of the shape of ``lo`` to a boolean of the same shape, so the
    three fingers (or one approach distance) are bisected at once. With ``active`` (a boolean),
    the loop is skipped where no entry is active: under vmap a while loop runs while any run of
    the batch needs it, so a rare back-off (an exact image's overshoot) costs nothing in a batch
    that has none, instead of ``n`` full ray casts per grasp. Where it runs, it runs the same
    ``n`` steps, so the result (kept by the caller only where active) is the same.
    """

    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        deep = deep_at(mid)
        return jnp.where(deep, lo, mid), jnp.where(deep, mid, hi)

    if active is None:
        return jax.lax.fori_loop(0, n, body, (lo, hi))
    need = jnp.any(active)
    _, lo, hi = jax.lax.while_loop(lambda c: need & (c[0] < n), lambda c: (c[0] + 1, *body(c[0], c[1:])),
                                   (jnp.asarray(0), lo, hi))
    return lo, hi


def _again_if(need: jax.Array, f, value):
    """``f()`` where ``need`` (a () boolean), else ``value``: a while loop of at most one pass, so
    that under vmap it is computed only when some run of the batch needs it (a ``lax.cond``
    under vmap computes both branches)."""
    def body(c):
        return False, f()
    return jax.lax.while_loop(lambda c: c[0], body, (need, value))[1]


def _palm_probes(gripper: Gripper) -> np.ndarray:
    """(P, 3) points on the palm's front disc and rim, EEF frame."""
    r, h = gripper.mj_model.geom_size[gripper.palm_geom_id][:2]
    z0 = float(gripper.mj_model.geom_pos[gripper.palm_geom_id][2])
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    rim = np.c_[r * np.cos(a), r * np.sin(a), np.full_like(a, z0 + h)]
    inner = np.c_[0.5 * r * np.cos(a), 0.5 * r * np.sin(a), np.full_like(a, z0 + h)]
    return np.concatenate([rim, inner, [[0.0, 0.0, z0 + h]]])


def hand_penetration(gripper: Gripper, geom: TrueGeometry, obj, T_obj_eef, q,
                     box_probes: jax.Array | None = None) -> jax.Array:
    """() deepest penetration of the open hand (pads' foam, links, palm) into the object; with
    ``box_probes`` ((P, 3), EEF frame) also of those points."""
    palm = jnp.asarray(_palm_probes(gripper), jnp.float32)
    if box_probes is not None:
        palm = jnp.concatenate([palm, box_probes])
    d_palm = jax.vmap(lambda p: sdf(geom, obj, p))(transform(T_obj_eef, palm))
    return jnp.maximum(jnp.max(finger_penetration(gripper, geom, obj, T_obj_eef, q)),
                       jnp.max(jnp.maximum(-d_palm, 0.0)))


def open_hand_boxes(gripper: Gripper):
    """The open hand as seven boxes in the EEF frame: the six link boxes at ``q_open`` and the
    palm's square inscribed in its disc. Returns rotations (7, 3, 3), centres (7, 3), and half
    sizes (7, 3) as a NumPy array (they set sample counts) (the palm last)."""
    _, _, link_R, link_t = gripper.kinematics(jnp.asarray(gripper.q_open, jnp.float32))
    r, h = (float(x) for x in gripper.mj_model.geom_size[gripper.palm_geom_id][:2])
    palm_t = jnp.asarray(gripper.mj_model.geom_pos[gripper.palm_geom_id], jnp.float32)
    R = jnp.concatenate([link_R, jnp.eye(3)[None]], 0)
    t = jnp.concatenate([link_t, palm_t[None]], 0)
    half = np.concatenate([np.asarray(gripper.link_half_size, np.float32),
                           np.asarray([[r / np.sqrt(2), r / np.sqrt(2), h]], np.float32)], 0)
    return R, t, half


def _box_surface(half: np.ndarray, spacing: float) -> np.ndarray:
    """(P, 3) points covering the six faces of a box (its own frame) at about ``spacing``."""
    grid = box_samples(half, spacing)                   # the box's filling; keep its faces
    return grid[np.any(np.isclose(np.abs(grid), half), -1)]


def open_hand_surface_probes(gripper: Gripper, spacing: float = 0.005) -> jax.Array:
    """(P, 3) EEF-frame points on every face of the open hand's seven boxes
    (:func:`open_hand_boxes`) at about ``spacing``: with them the approach stops before any part
    of those boxes enters the object, so the volume they swept is free space (the default probes
    cover the pads, a few points per link and the palm's front, and leave the box sides open)."""
    R, t, half = open_hand_boxes(gripper)
    pts = []
    for b, h in enumerate(np.asarray(half, np.float64)):
        local = jnp.asarray(_box_surface(h, spacing), jnp.float32)
        pts.append(local @ R[b].T + t[b])
    return jnp.concatenate(pts)


def approach(gripper: Gripper, geom: TrueGeometry, obj: jax.Array, T_world_obj: jax.Array,
             T_world_eef: jax.Array, travel: jax.Array | float, n_steps: int = 48, n_bisect: int = 8,
             stop_compression: float = 0.0005, axis_eef: jax.Array | None = None,
             box_probes: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """Move the open hand straight along ``axis_eef`` (default: EEF z) until first contact.

    The arm's motion is abstracted: the wrist translates by up to ``travel`` metres. Contact is
    any part of the open hand penetrating the object by ``stop_compression`` (the force-torque
    sensors of §4.1.3), found on the SDF and checked on the exact pad images.

    Args:
      axis_eef: (3,) unit direction of the motion in the wrist's own frame (so an error of the
        wrist's orientation turns the motion with it, as on a real arm).
      box_probes: more points of the hand to keep out of the object, (P, 3) EEF frame
        (:func:`open_hand_surface_probes`, for a swept volume that is free space).

    Returns:
      T_world_eef at contact (or after the full travel), (4, 4); and whether contact happened.
    """
    axis_eef = jnp.array([0.0, 0.0, 1.0]) if axis_eef is None else axis_eef
    T_obj_eef0 = inverse(T_world_obj) @ T_world_eef
    axis = T_obj_eef0[:3, :3] @ axis_eef
    axis_w = T_world_eef[:3, :3] @ axis_eef
    q_open = jnp.asarray(gripper.q_open, jnp.float32)

    def pen(d):
        T = T_obj_eef0.at[:3, 3].add(d * axis)
        return hand_penetration(gripper, geom, obj, T, q_open, box_probes)

    grid = jnp.linspace(0.0, 1.0, n_steps) * travel
    hit = jax.vmap(pen)(grid) >= stop_compression
    touched = hit.any()
    k = jnp.argmax(hit)
    hi = jnp.where(touched, grid[k], travel)
    lo = jnp.where(touched, grid[jnp.maximum(k - 1, 0)], travel)

    lo, _ = _bisect(lambda d_: pen(d_) >= stop_compression, lo, hi, n_bisect)
    d = jnp.where(touched & (k > 0), lo, jnp.where(touched, 0.0, travel))

    # Walls thinner than about two SDF cells are invisible to the search above: where the exact
    # tactile images at the stop show an overshoot, back off along the approach by bisection on
    # the exact images (ray casting), so that no pad starts the closing over-compressed.
    def exact_max(d_):
        T = T_world_eef.at[:3, 3].add(d_ * axis_w)
        return jnp.max(pad_compression(gripper, geom, obj, T_world_obj, *_pads_world(gripper, T, q_open)))

    over = exact_max(d) > 2.0 * stop_compression

    lo2, _ = _bisect(lambda d_: exact_max(d_) >= stop_compression, jnp.zeros(()), d, n_bisect, active=over)
    d = jnp.where(over, lo2, d)
    return T_world_eef.at[:3, 3].add(d * axis_w), touched & (k > 0)


def _triangle_spheres(tris: Triangles) -> tuple[jax.Array, jax.Array]:
    """Bounding spheres of the triangles: centroids (F, 3) and radii (F,), for culling."""
    centroid = tris.v0 + (tris.e1 + tris.e2) / 3.0
    r2 = [dot(d, d) for d in map(xyz, (centroid - tris.v0, centroid - tris.v0 - tris.e1,
                                        centroid - tris.v0 - tris.e2))]
    radius = jnp.sqrt(jnp.maximum(jnp.maximum(r2[0], r2[1]), r2[2]))
    return centroid, radius


def box_overlaps_triangles(tris: Triangles, centre: jax.Array, R: jax.Array, half: jax.Array) -> jax.Array:
    """(F,) whether each triangle overlaps the box (separating-axis test, 13 axes).

    Args:
      tris: triangles in the frame of ``centre``/``R`` (F of them; masked slots never overlap).
      centre: (3,) box centre; R: (3, 3) box axes as columns; half: (3,) half sizes.
    """
    # per coordinate (geometry.vec): the vertices in the box frame as (F,) columns
    v0 = in_frame(xyz(tris.v0 - centre), R)
    e1, e2 = in_frame(xyz(tris.e1), R), in_frame(xyz(tris.e2), R)
    v1 = tuple(a + b for a, b in zip(v0, e1))
    v2 = tuple(a + b for a, b in zip(v0, e2))

    def separated(axis):                                                  # axis: (F,) × 3
        p0, p1, p2 = dot(v0, axis), dot(v1, axis), dot(v2, axis)
        r = jnp.abs(axis[0]) * half[0] + jnp.abs(axis[1]) * half[1] + jnp.abs(axis[2]) * half[2]
        return (jnp.maximum(jnp.maximum(p0, p1), p2) < -r) | (jnp.minimum(jnp.minimum(p0, p1), p2) > r)

    sep = jnp.zeros_like(v0[0], bool)
    for k in range(3):                                                    # the box's own axes
        lo = jnp.minimum(jnp.minimum(v0[k], v1[k]), v2[k])
        hi = jnp.maximum(jnp.maximum(v0[k], v1[k]), v2[k])
        sep = sep | (lo > half[k]) | (hi < -half[k])
    edges = (tuple(b - a for a, b in zip(v0, v1)), tuple(b - a for a, b in zip(v1, v2)),
             tuple(b - a for a, b in zip(v2, v0)))
    sep = sep | separated(cross(edges[0], edges[1]))                     # the triangle's normal
    zero = jnp.zeros_like(v0[0])
    for f in edges:                                                       # box axis × edge
        for a in ((zero, -f[2], f[1]), (f[2], zero, -f[0]), (-f[1], f[0], zero)):
            sep = sep | separated(a)
    return tris.mask & ~sep


def _first_link_hits(gripper: Gripper, geom: TrueGeometry, obj, T_obj_eef, grid, swept, s,
                     k_triangles: int, shrink: float, window: int = 4):
    """Exact sweep check of the link boxes (shrunk by ``shrink``) against the object's triangles.

    The closing samples are taken in windows of ``window``. Per link and window, the triangles
    whose bounding sphere reaches one of the window's boxes (a sphere-against-oriented-box bound)
    are the candidates; the ``k_triangles`` nearest of them are tested exactly (separating axes).
    A window with more candidates than that is *unsure*: it gives no free space (see
    :func:`close_fingers`), since an overlap could hide among the untested triangles.

    Args:
      swept: the gripper's kinematics at every sample of ``grid`` (EEF frame).

    Returns (3,) the index of the first closing sample (of ``grid``, up to each finger's ``s``)
    at which a link of the finger overlaps a tested triangle (len(grid) where none does), and an
    (S, 6) flag of the samples whose window was unsure.
    """
    tris = Triangles(*(a[obj] for a in geom.tris))
    k = min(k_triangles, tris.v0.shape[0])
    n_s = grid.shape[0]
    n_w = -(-n_s // window)
    pad = n_w * window - n_s
    half = jnp.asarray(gripper.link_half_size, jnp.float32) - shrink             # (6, 3)
    R_o = jnp.einsum("ij,sljk->slik", T_obj_eef[:3, :3], swept[2])               # (S, 6, 3, 3)
    t_o = swept[3] @ T_obj_eef[:3, :3].T + T_obj_eef[:3, 3]                      # (S, 6, 3)
    used = grid[:, None] <= jnp.repeat(s, 2)[None, :] + 1e-6                      # (S, 6)
    centroid, radius = _triangle_spheres(tris)

    def windows(a):                                                              # (S, ...) -> (n_w, window, ...)
        a = jnp.concatenate([a, jnp.repeat(a[-1:], pad, 0)], 0) if pad else a
        return a.reshape((n_w, window) + a.shape[1:])

    def one_link(R_l, t_l, used_l, half_l):
        R_w, t_w = windows(R_l), windows(t_l)
        used_w = jnp.concatenate([used_l, jnp.zeros(pad, bool)]).reshape(n_w, window)

        def one_window(args):
            R_s, t_s, u_s = args                                                 # (W, 3, 3), (W, 3), (W,)
            # the centroids in each box's frame, per coordinate (geometry.vec): (W, F) each
            t_box = jnp.einsum("wj,wjk->wk", t_s, R_s)                           # (W, 3)
            local = in_frame(xyz(centroid), jnp.moveaxis(R_s, 0, -1)[..., None])  # (W, 1) axes
            out2 = 0.0
            for ax in range(3):
                out2 = out2 + jnp.maximum(jnp.abs(local[ax] - t_box[:, ax, None]) - half_l[ax], 0.0) ** 2
            gap = jnp.sqrt(out2) - radius                                        # (W, F)
            gap = jnp.where(u_s[:, None] & tris.mask[None], gap, jnp.inf).min(0)   # (F,)
            _, near = jax.lax.top_k(-gap, k)
            sub = Triangles(*(a[near] for a in tris))
            sub = sub._replace(mask=sub.mask & (gap[near] <= 0))
            hits = jax.vmap(lambda R_, t_: jnp.any(box_overlaps_triangles(sub, t_, R_, half_l)))(R_s, t_s)
            return hits & u_s, jnp.sum(gap <= 0) > k

        hits, unsure = jax.lax.map(one_window, (R_w, t_w, used_w))              # (n_w, W), (n_w,)
        hits = hits.reshape(-1)[:n_s]
        unsure = jnp.repeat(unsure, window)[:n_s]
        return jnp.where(hits.any(), jnp.argmax(hits), n_s), unsure

    first, unsure = jax.vmap(one_link, in_axes=(1, 1, 1, 0), out_axes=(0, 1))(R_o, t_o, used, half)
    return jnp.minimum(first[0::2], first[1::2]), unsure


def close_fingers(gripper: Gripper, geom: TrueGeometry, obj: jax.Array, T_world_obj: jax.Array,
                  T_world_eef: jax.Array, stop_compression: float = 0.001, n_steps: int = 64,
                  n_bisect: int = 7, n_backoff: int = 8, k_links: int = 256,
                  link_shrink: float = 0.002, max_compression: float | None = None) -> Grasp:
    """Close Fingers (§4.1.3): each finger closes until contact or its joint limit.

    The three fingers close independently along a coupled proximal/distal motion. Contact is the
    foam penetration (or a link's non-sensing face) reaching ``stop_compression``, found on
    ``n_steps`` samples of the motion and refined by ``n_bisect`` bisection steps, using the
    object's signed distance field. The final tactile images are exact (ray casting against the
    object's triangles); where they show more than ``max_compression`` (default: twice the stop
    compression; the sensor model passes the signal peak, beyond which a reading is ambiguous)
    because the SDF is coarse there (a thin wall, a sharp edge), the finger is backed off by
    ``n_backoff`` bisection steps on the exact images.
    Before that, the link boxes, shrunk by ``link_shrink`` (the margin free-space marking uses),
    are swept exactly against the ``k_links`` nearest triangles of each window of samples
    (separating axes); a finger whose link would overlap the object stops at the sample before.
    Samples from a link's first overlap on, and samples whose window had more candidate triangles
    than it tests, give no free space. So no swept sample that free space is marked from overlaps
    the object, thin walls included. Open Fingers is the reset to
    ``gripper.q_open``.

    Args:
      obj: () int object id into ``geom``; T_world_obj, T_world_eef: (4, 4) true poses.
    """
    T_obj_eef = inverse(T_world_obj) @ T_world_eef
    pen_at = lambda s: finger_penetration(gripper, geom, obj, T_obj_eef, closing_q(gripper, s))
    grid = jnp.linspace(0.0, 1.0, n_steps)
    pen = jax.vmap(lambda s: pen_at(jnp.full(3, s)))(grid)                       # (S, 3)
    hit = pen >= stop_compression
    any_hit = hit.any(0)
    k = jnp.argmax(hit, axis=0)                                                   # first contact
    hi = jnp.where(any_hit, grid[k], 1.0)
    lo = jnp.where(any_hit, grid[jnp.maximum(k - 1, 0)], 1.0)
    lo = jnp.where(any_hit & (k == 0), 0.0, lo)

    lo, hi = _bisect(lambda s_: pen_at(s_) >= stop_compression, lo, hi, n_bisect)
    s = jnp.where(any_hit, lo, 1.0)            # the last configuration short of the threshold

    def exact(s_):
        """Per-finger maximum exact compression (3,), the images, their cull flags and the pad
        frames at closing s_."""
        R_w, t_w = _pads_world(gripper, T_world_eef, closing_q(gripper, s_))
        c, overflow = pad_compression(gripper, geom, obj, T_world_obj, R_w, t_w, return_overflow=True)
        return jnp.maximum(c[0::2].max(1), c[1::2].max(1)), c, overflow, R_w, t_w

    # The SDF cannot resolve walls thinner than about two cells. First, the links' non-sensing
    # faces: an exact sweep of the link boxes against the triangles stops a finger at the last
    # sample before its first overlap.
    swept = jax.vmap(lambda s_: gripper.kinematics(closing_q(gripper, jnp.full(3, s_))))(grid)
    first, unsure = _first_link_hits(gripper, geom, obj, T_obj_eef, grid, swept, s, k_links,
                                     link_shrink)
    link_overflow = unsure[:, 0::2].any(0) | unsure[:, 1::2].any(0)
    hit_link = first < n_steps
    s = jnp.where(hit_link, jnp.minimum(s, grid[jnp.maximum(first - 1, 0)] * (first > 0)), s)
    any_hit = any_hit | hit_link
    # Then the pads: where the exact images show an overshoot, back the finger off by bisection
    # on the exact compression (the open hand starts clear: the approach checks it).
    limit = 2.0 * stop_compression if max_compression is None else max_compression
    at_s = exact(s)
    over = at_s[0] > limit
    lo2, _ = _bisect(lambda s_: exact(s_)[0] >= stop_compression, jnp.zeros(3), s, n_backoff, active=over)
    s = jnp.where(over, lo2, s)
    q = closing_q(gripper, s)
    # the images where the fingers stopped: those already computed, unless a finger backed off
    _, compression, overflow, R_w, t_w = _again_if(jnp.any(over), lambda: exact(s), at_s)

    sw_R = jnp.einsum("ij,sljk->slik", T_world_eef[:3, :3], swept[2])
    sw_t = swept[3] @ T_world_eef[:3, :3].T + T_world_eef[:3, 3]
    # free space comes only from samples before a link's first overlap (a finger whose link
    # already overlaps at the open pose contributes none), and none from samples whose exact
    # check was unsure (too many candidate triangles)
    before = jnp.arange(n_steps)[:, None] < first[None, :]
    mask = jnp.repeat((grid[:, None] <= s[None, :] + 1e-6) & before, 2, axis=1) & ~unsure  # (S, 6)
    return Grasp(q, s, any_hit, compression, R_w, t_w, sw_R, sw_t, mask, overflow, link_overflow)


def _bases_inside(gripper: Gripper, geom: TrueGeometry, obj, base_obj: jax.Array) -> jax.Array:
    """(n,) sensel bases (object frame) deeper inside the object than half the foam, by the
    signed field: a sensel there reads as fully compressed."""
    return jax.vmap(lambda p: sdf(geom, obj, p))(base_obj) < -0.5 * gripper.pad.foam


def sensels_inside(gripper: Gripper, geom: TrueGeometry, obj, T_world_obj, pad_R_w, pad_t_w) -> jax.Array:
    """(6, n) sensels whose base lies inside the object (deeper than half the foam): the pad is
    behind the surface, not pressed on it, so the hand passes through the object."""
    base_w = jnp.einsum("lij,nj->lni", pad_R_w, jnp.asarray(gripper.sensels_pad(), jnp.float32)) + pad_t_w[:, None]
    base_obj = transform(inverse(T_world_obj), base_w.reshape(-1, 3))
    return _bases_inside(gripper, geom, obj, base_obj).reshape(base_w.shape[:2])


def pad_compression(gripper: Gripper, geom: TrueGeometry, obj, T_world_obj, pad_R_w, pad_t_w,
                    k_triangles: int = 384, return_overflow: bool = False):
    """(6, n) exact foam compression of every sensel (ray casting along the pad normals).

    Each pad casts its rays only against the ``k_triangles`` triangles that may reach its foam
    box (6 × 3 × 0.4 cm), ranked by a lower bound of their distance to the box (the larger of
    bounding sphere against box and triangle plane against box). The cull is exact while no more
    than ``k_triangles`` triangles pass that bound (fans of thin triangles, as at the stem of a
    revolved glass, need a few hundred); with ``return_overflow`` a (6,) flag says where more did.
    The test suite checks the images against trimesh ray casting.
    """
    foam = gripper.pad.foam
    T_obj_world = inverse(T_world_obj)
    tris = Triangles(*(a[obj] for a in geom.tris))
    k = min(k_triangles, tris.v0.shape[0])
    centroid, radius = _triangle_spheres(tris)
    sensels = jnp.asarray(gripper.sensels_pad(), jnp.float32)

    half = jnp.array([gripper.pad.size_x / 2, gripper.pad.size_y / 2, foam / 2], jnp.float32)

    def one_pad(R_w, t_w):
        # rank triangles by a lower bound of their distance to the pad's foam box (pad frame)
        R_o = T_obj_world[:3, :3] @ R_w
        centre = transform(T_obj_world, t_w[None])[0] + R_o[:, 2] * (foam / 2)
        # per coordinate (geometry.vec): (F,) columns in the pad frame
        nrm = xyz(tris.normal)
        c_pad, n_pad = in_frame(xyz(centroid - centre), R_o), in_frame(nrm, R_o)
        out2, extent = 0.0, 0.0
        for ax in range(3):
            out2 = out2 + (c_pad[ax] - jnp.clip(c_pad[ax], -half[ax], half[ax])) ** 2
            extent = extent + jnp.abs(n_pad[ax]) * half[ax]
        sphere_gap = jnp.sqrt(out2) - radius
        # the plane of a long sliver triangle can stay far from the box even when its bounding
        # sphere does not: the larger of the two lower bounds ranks the triangles
        plane_gap = jnp.abs(dot(xyz(centre - tris.v0), nrm)) - extent
        gap = jnp.maximum(sphere_gap, plane_gap)
        _, near = jax.lax.top_k(jnp.where(tris.mask, -gap, -jnp.inf), k)
        sub = Triangles(*(a[near] for a in tris))
        base = transform(T_obj_world, sensels @ R_w.T + t_w)
        normal = T_obj_world[:3, :3] @ R_w[:, 2]
        t, _ = jax.vmap(lambda o: ray_cast(sub, o, normal))(base)
        inside = _bases_inside(gripper, geom, obj, base)
        c = jnp.clip(foam - jnp.where(jnp.isfinite(t), t, 2 * foam), 0.0, foam)
        return jnp.where(inside, foam, c), jnp.sum(gap <= 0) > k

    c, overflow = jax.vmap(one_pad)(pad_R_w, pad_t_w)
    return (c, overflow) if return_overflow else c
