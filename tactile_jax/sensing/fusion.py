"""Data fusion (§4.1.2): the cumulative contact cloud, the occupancy grid, the free-space cloud.

Everything has a fixed shape so that a run scans over exploration steps without recompiling.

* :class:`ContactCloud` — the cumulative contact cloud PC_cum^cont as a fixed-capacity voxel
  grid filter. Each slot holds the mean of all contact points that fell into one voxel (with
  their count), so after any sequence of updates it equals the voxel-grid filter of all points
  seen so far. When more voxels are occupied than there are slots, the voxels with the largest
  keys are dropped and ``overflow`` is set.
* :class:`Occupancy` — a dense 3-D occupancy grid (unknown / free / occupied) of fixed size
  around the object, instead of the paper's octree: a fixed-shape array is what jit and vmap
  need, and at 1 cm cells a 64³ grid (64 cm) holds box B of eq. 4 for objects up to 20 cm.
  Contacts mark their cells occupied; cells whose centres the link boxes swept through are free
  (occupied wins). Optionally the grid also keeps each free cell centre's **clearance**: how
  deep it lies inside a swept box (the largest over the boxes), a certified lower bound of its
  distance to any surface, since the swept boxes are free of the object.
* :func:`free_space_cloud` — PC_free: the centres of the wholly free ``res_free`` cubes inside
  box B of eq. 4, in a fixed-capacity buffer with a mask.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
_KEY_BITS = 10                      # 1024 voxels per axis in the packed key
_KEY_HALF = 1 << (_KEY_BITS - 1)


class ContactCloud(NamedTuple):
    """Fixed-capacity cumulative contact cloud (world frame).

    points: (C, 3) voxel means; count: (C,) number of raw points per slot (0: empty).
    overflow: () bool, True once a voxel had to be dropped.
    grasp: optionally (C,) int32, the grasp (the :func:`add_points` call, counted from 0) that
    last added to each slot, −1 where empty; n_grasps: () int32, the calls so far. A cloud made
    with ``empty_cloud(C, grasp_ids=True)`` keeps them (grasps share one wrist error each, so
    distances between the points of one grasp are free of it); without, both are None.
    """

    points: jax.Array
    count: jax.Array
    overflow: jax.Array
    grasp: jax.Array | None = None
    n_grasps: jax.Array | None = None

    @property
    def mask(self) -> jax.Array:
        return self.count > 0


def empty_cloud(capacity: int, grasp_ids: bool = False) -> ContactCloud:
    """An empty cloud of ``capacity`` slots; ``grasp_ids`` (static) also tracks each slot's grasp."""
    if not grasp_ids:
        return ContactCloud(jnp.zeros((capacity, 3)), jnp.zeros(capacity), jnp.array(False))
    return ContactCloud(jnp.zeros((capacity, 3)), jnp.zeros(capacity), jnp.array(False),
                        jnp.full(capacity, -1, jnp.int32), jnp.int32(0))


def _voxel_key(p: jax.Array, res: float) -> jax.Array:
    """Packed int32 key of the voxel of each point (coordinates within ±512 voxels)."""
    i = jnp.clip(jnp.floor(p / res).astype(jnp.int32) + _KEY_HALF, 0, 2 * _KEY_HALF - 1)
    return (i[..., 0] << (2 * _KEY_BITS)) | (i[..., 1] << _KEY_BITS) | i[..., 2]


def add_points(cloud: ContactCloud, points: jax.Array, valid: jax.Array, res: float) -> ContactCloud:
    """Append (M, 3) points (where ``valid``) and voxel-filter at ``res`` metres.

    Points must lie within ±512·res of the world origin (±1.5 m at 3 mm). With grasp ids the
    new points are grasp ``cloud.n_grasps``; a voxel two grasps share keeps the later's id.
    """
    cap = cloud.points.shape[0]
    p = jnp.concatenate([cloud.points, points])
    w = jnp.concatenate([cloud.count, valid.astype(cloud.count.dtype)])
    big = jnp.iinfo(jnp.int32).max
    key = jnp.where(w > 0, _voxel_key(p, res), big)
    order = jnp.argsort(key)
    key, p, w = key[order], p[order], w[order]
    new_seg = jnp.concatenate([jnp.ones(1, bool), key[1:] != key[:-1]])
    seg = jnp.cumsum(new_seg) - 1                                  # segment id per entry
    n = p.shape[0]
    wsum = jax.ops.segment_sum(w, seg, num_segments=n)
    psum = jax.ops.segment_sum(p * w[:, None], seg, num_segments=n)
    seg_key = jax.ops.segment_max(key, seg, num_segments=n)
    real = (wsum > 0) & (seg_key != big)
    n_real = jnp.sum(real)
    mean = psum / jnp.where(real, wsum, 1.0)[:, None]
    keep = real[:cap]
    grasp = n_grasps = None
    if cloud.grasp is not None:
        g = jnp.concatenate([cloud.grasp, jnp.full(points.shape[0], cloud.n_grasps, jnp.int32)])[order]
        g = jax.ops.segment_max(jnp.where(w > 0, g, -1), seg, num_segments=n)
        grasp, n_grasps = jnp.where(keep, g[:cap], -1), cloud.n_grasps + 1
    return ContactCloud(jnp.where(keep[:, None], mean[:cap], 0.0), jnp.where(keep, wsum[:cap], 0.0),
                        cloud.overflow | (n_real > cap), grasp, n_grasps)


class Occupancy(NamedTuple):
    """Dense occupancy grid. state: (G, G, G) int8 (UNKNOWN/FREE/OCCUPIED); origin: (3,) world
    position of cell (0, 0, 0)'s corner; res: () cell side.

    clear: (G, G, G) float32, each cell centre's clearance (m): the largest depth at which it lies
    inside any swept box (shrunk like the free marking), 0 where it lies in none; a lower bound of
    its distance to anything that is not free space. Shape (0, 0, 0) when the grid does not keep it
    (the default: the paper's free space needs only ``state``).
    """

    state: jax.Array
    origin: jax.Array
    res: jax.Array
    clear: jax.Array


def empty_occupancy(centre: jax.Array, size: int = 64, res: float = 0.01, clearance: bool = False) -> Occupancy:
    """A grid of ``size``³ cells of side ``res`` centred at ``centre`` (world frame); with
    ``clearance`` (static) it also keeps each cell's clearance (:class:`Occupancy`)."""
    centre = jnp.asarray(centre, jnp.float32)
    return Occupancy(jnp.zeros((size,) * 3, jnp.int8), centre - 0.5 * size * res, jnp.float32(res),
                     jnp.zeros((size,) * 3 if clearance else (0, 0, 0), jnp.float32))


def _cells(occ: Occupancy, p: jax.Array):
    g = occ.state.shape[0]
    i = jnp.floor((p - occ.origin) / occ.res).astype(jnp.int32)
    inside = jnp.all((i >= 0) & (i < g), axis=-1)
    return jnp.clip(i, 0, g - 1), inside


def mark(occ: Occupancy, points: jax.Array, valid: jax.Array, value: int) -> Occupancy:
    """Mark the cells of (M, 3) points (where valid and inside the grid) FREE or OCCUPIED.

    States are ordered UNKNOWN < FREE < OCCUPIED and a mark never lowers a cell, so FREE never
    overwrites OCCUPIED, and the scatter (a max) is deterministic with repeated cells.
    """
    i, inside = _cells(occ, points.reshape(-1, 3))
    ok = valid.reshape(-1) & inside
    flat = (i[:, 0] * occ.state.shape[1] + i[:, 1]) * occ.state.shape[2] + i[:, 2]
    state = occ.state.reshape(-1).at[flat].max(jnp.where(ok, jnp.int8(value), jnp.int8(UNKNOWN)))
    return occ._replace(state=state.reshape(occ.state.shape))


def box_samples(half_size: np.ndarray, spacing: float) -> np.ndarray:
    """(P, 3) points filling a box of the given half sizes (local frame) at about ``spacing``."""
    n = np.maximum(2, np.ceil(2 * np.asarray(half_size) / spacing).astype(int) + 1)
    axes = [np.linspace(-h, h, k) for h, k in zip(half_size, n)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def mark_swept_links(occ: Occupancy, link_R: jax.Array, link_t: jax.Array, mask: jax.Array,
                     samples: jax.Array, half_size: jax.Array, shrink: float = 0.002) -> Occupancy:
    """Mark the cells swept by the link boxes free.

    A cell becomes free only when its *centre* lies inside a swept link box shrunk by ``shrink``
    (links stop within about a millimetre of the surface), so every free cell centre is object-
    free space. Cells are found through points that fill each box (spacing below the cell side).

    Args:
      link_R, link_t: (S, L, 3, 3), (S, L, 3) link box poses along the motion (world).
      mask: (S, L) which samples the links really passed through.
      samples: (P, 3) points filling one link box in its own frame (:func:`box_samples`).
      half_size: (3,) half sizes of the link box.
    """
    pts = jnp.einsum("slij,pj->slpi", link_R, samples) + link_t[:, :, None]      # (S, L, P, 3)
    i, inside = _cells(occ, pts)
    centre = occ.origin + (i + 0.5) * occ.res
    local = jnp.einsum("slji,slpj->slpi", link_R, centre - link_t[:, :, None])
    in_box = jnp.all(jnp.abs(local) <= jnp.asarray(half_size) - shrink, -1)
    valid = mask[:, :, None] & in_box & inside
    if occ.clear.size:      # the centre's depth in this box: its distance to the box's faces
        depth = jnp.min(jnp.asarray(half_size) - shrink - jnp.abs(local), -1)
        occ = _raise_clear(occ, i, valid, depth)
    return mark(occ, centre, valid, FREE)


def _raise_clear(occ: Occupancy, i: jax.Array, valid: jax.Array, depth: jax.Array) -> Occupancy:
    """clear[i] = max(clear[i], depth) where valid (a scatter-max: deterministic with repeats)."""
    g = occ.state.shape
    i = i.reshape(-1, 3)
    flat = (i[:, 0] * g[1] + i[:, 1]) * g[2] + i[:, 2]
    clear = occ.clear.reshape(-1).at[flat].max(jnp.where(valid.reshape(-1), depth.reshape(-1), 0.0))
    return occ._replace(clear=clear.reshape(g))


def swept_box_depth(u: jax.Array, v: jax.Array, h: jax.Array, length) -> jax.Array:
    """The largest depth of a point inside a box that moves along a straight line: the maximum over
    s in [0, ``length``] of min_k (h_k − |u_k − s·v_k|), with u the point in the box frame at
    s = 0, v the motion per unit s in that frame and h the half sizes. Negative: the box never
    contains the point. Exact: the depth is the minimum of six lines in s, so its maximum lies at
    an end of the interval or where two of the lines cross, and all 2 + 15 candidates are tried.
    Any s gives a certified depth (the ball of that radius lies in the box at s).
    """
    a = jnp.concatenate([h - u, h + u], -1)              # line j: a_j + b_j · s
    b = jnp.concatenate([v, -v], -1)
    i, j = np.triu_indices(6, 1)
    db = b[..., i] - b[..., j]
    cross = jnp.where(jnp.abs(db) > 1e-12, (a[..., j] - a[..., i]) / jnp.where(jnp.abs(db) > 1e-12, db, 1.0), 0.0)
    s = jnp.concatenate([jnp.zeros_like(cross[..., :1]), jnp.full_like(cross[..., :1], length), cross], -1)
    s = jnp.clip(s, 0.0, jnp.maximum(length, 0.0))
    depth = jnp.min(a[..., None, :] + b[..., None, :] * s[..., :, None], -1)     # (..., 17)
    return jnp.max(depth, -1)


def mark_swept_prisms(occ: Occupancy, box_R: jax.Array, box_t: jax.Array, half: jax.Array, axis: jax.Array,
                      length: jax.Array, valid: jax.Array, shrink: float = 0.002) -> Occupancy:
    """Mark free the cells whose centres lie in the volume that boxes sweep along a straight line.

    Box b (axes ``box_R[b]``, centre ``box_t[b]``, half sizes ``half[b]`` shrunk by ``shrink``)
    moves by s · ``axis`` for s in [0, ``length``] (the approach of §4.1.2: the open hand
    translates until first contact). A cell centre c is inside the swept volume when the
    per-axis intervals of s at which |R_bᵀ(c − t_b − s·axis)| ≤ half_b − shrink intersect in
    [0, length]: exact, with no sampling along the path. Occupied cells stay occupied.

    Args:
      box_R, box_t, half: (B, 3, 3), (B, 3), (B, 3) the boxes at the start of the motion (world).
      axis: (3,) unit direction of the motion; length: () how far (≤ 0: nothing is marked).
      valid: () whether the motion happened at all (False marks nothing).
    """
    g = occ.state.shape[0]
    idx = jnp.stack(jnp.meshgrid(*(jnp.arange(g),) * 3, indexing="ij"), -1).reshape(-1, 3)
    c = occ.origin + (idx + 0.5) * occ.res                                          # (G³, 3)

    def one(R, t, h):
        u = (c - t) @ R                                   # the cell centres in the box frame at s = 0
        v = axis @ R                                      # the motion in the box frame
        h = h - shrink
        moving = jnp.abs(v) > 1e-9
        safe = jnp.where(moving, v, 1.0)
        a, b = (u - h) / safe, (u + h) / safe
        still_in = jnp.abs(u) <= h
        lo = jnp.where(moving, jnp.minimum(a, b), jnp.where(still_in, -jnp.inf, jnp.inf))
        hi = jnp.where(moving, jnp.maximum(a, b), jnp.where(still_in, jnp.inf, -jnp.inf))
        inside = jnp.maximum(jnp.max(lo, -1), 0.0) <= jnp.minimum(jnp.min(hi, -1), length)
        depth = swept_box_depth(u, jnp.broadcast_to(v, u.shape), h, length) if occ.clear.size else None
        return inside, depth

    inside, depth = jax.vmap(one)(box_R, box_t, half)
    inside = jnp.any(inside, 0) & valid & (length > 0)
    state = jnp.where(inside.reshape(occ.state.shape) & (occ.state == UNKNOWN), jnp.int8(FREE), occ.state)
    if occ.clear.size:
        depth = jnp.where(inside, jnp.maximum(jnp.max(depth, 0), 0.0), 0.0).reshape(occ.state.shape)
        occ = occ._replace(clear=jnp.maximum(occ.clear, depth))
    return occ._replace(state=state)


def clearance_at(occ: Occupancy, points: jax.Array) -> jax.Array:
    """(K,) the clearance of the cells holding (K, 3) world points (0 outside the grid): for the
    free-space points of :func:`free_space_cloud`, which are cell centres, their own certified
    distance to anything not known to be free. Needs a grid that keeps it (``clearance=True``)."""
    if not occ.clear.size:
        raise ValueError("clearance_at: this occupancy grid keeps no clearance; make it with "
                         "empty_occupancy(..., clearance=True) (FusionConfig.free_clearance=True)")
    i, inside = _cells(occ, points)
    return jnp.where(inside, occ.clear[i[..., 0], i[..., 1], i[..., 2]], 0.0)


def free_space_cloud(occ: Occupancy, cloud: ContactCloud, s_obj_max: float = 0.2,
                     res_free: float = 0.04, occ_res: float = 0.01, capacity: int = 1024):
    """PC_free of eq. 4: the centres of the free ``res_free`` cubes inside box B.

    B is centred at the centroid of the contact cloud with sides B^cont + 2·s_obj_max. The grid
    is read at the resolution ``res_free`` (an octree queried at that depth): cubes of
    ``res_free / occ_res`` cells per axis, on the grid's lattice. A cube is free when *every* cell
    in it is free (unknown counts as not free), and the centre of its central cell is the
    free-space point (free by construction). That point lies about res_free / 2 (in every axis;
    half a cell less for an even number of cells) from anything not known to be free, which is
    what eq. 9's d_thresh = res_free / 2 assumes: the true object pays almost no free-space error.
    (A free cell picked inside a partly free cube can sit next to the surface, and the true pose
    would then be penalised more than wrong ones.)

    Returns ``(points (K, 3), mask (K,))`` with K = ``capacity``; if more cubes are free, the ones
    nearest the contact centroid are kept.

    Args:
      occ_res: the grid's cell side (static: ``occ.res`` is traced); res_free must be a whole
        multiple of it, and the grid's side a multiple of the cube.
    """
    g = occ.state.shape[0]
    k = int(round(res_free / occ_res))
    if k < 1 or abs(k * occ_res - res_free) > 1e-6 * res_free or g % k:
        raise ValueError(f"free space: res_free ({res_free}) must be a whole multiple of the grid's "
                         f"cell side occ_res ({occ_res}) that divides the grid ({g} cells)")
    n = g // k
    m = cloud.mask
    any_pts = jnp.any(m)
    big = 1e6
    lo_c = jnp.min(jnp.where(m[:, None], cloud.points, big), 0)
    hi_c = jnp.max(jnp.where(m[:, None], cloud.points, -big), 0)
    centroid = jnp.sum(cloud.points * cloud.count[:, None], 0) / jnp.maximum(jnp.sum(cloud.count), 1)
    half = 0.5 * jnp.where(any_pts, hi_c - lo_c, 0.0) + s_obj_max                       # eq. 4
    whole = jnp.all((occ.state == FREE).reshape(n, k, n, k, n, k), axis=(1, 3, 5)).reshape(-1)
    idx = jnp.stack(jnp.meshgrid(*(jnp.arange(n),) * 3, indexing="ij"), -1).reshape(-1, 3)
    # the point is the cube's central cell centre (for even k, the one just above the middle):
    # free by construction, where the cube's geometric centre is a cell corner that a wall
    # thinner than a cell could pass through
    centre = occ.origin + (idx * k + k // 2 + 0.5) * occ.res
    d = jnp.abs(centre - centroid)
    ok = whole & jnp.all(d <= half, -1) & any_pts
    cap = min(capacity, n ** 3)
    _, pick = jax.lax.top_k(jnp.where(ok, -jnp.sum(d * d, -1), -jnp.inf), cap)
    valid = ok[pick]
    return jnp.where(valid[:, None], centre[pick], 0.0), valid
