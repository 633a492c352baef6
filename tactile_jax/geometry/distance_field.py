"""Distance fields: the O(1) nearest-neighbour query behind every likelihood and ICP step.

Each object gets two cubic grids of exact distances to its *fine* surface cloud (the quantity the
paper reads from its k-d tree ``KT_db,obj``, eq. 5), computed with a cKDTree at the nodes:

* the **near grid**, ``G³`` nodes (default 64³) reaching ``margin`` (default 2 cm) beyond the
  cloud's bounding box, with isotropic spacing ``h``: 3.8 mm for a 20 cm object, 2.2 mm for a
  10 cm one. Each node also stores the indices of its ``K = 6`` closest fine-cloud points
  (uint16 when the cloud has fewer than 65,535 points, to halve the memory).
* the **far grid**, ``Gf³`` nodes (default 48³) reaching ``far_margin`` (default 22 cm, i.e.
  ``d_outlier`` + margin) beyond the box, spacing about 1.4 cm. It keeps distances up to
  ``d_outlier = 20 cm`` meaningful for hypotheses that put points well off the object.

Lookups, for one point in the object frame (vmap for many):

* :func:`field_distance` — the fast path of the likelihoods. Inside the near grid: trilinear
  interpolation (measured over the 45 built-in objects: error within 0.75 h, 99th percentile
  below 0.5 h; the distance to a
  point cloud has kinks at the points and at medial ridges that no interpolation resolves).
  Between the grids: the larger of two lower bounds, the far grid's Lipschitz bound
  max_c (d(c) − |x − c|) over the 8 surrounding far nodes c, and the near grid's outside bound
  below; measured within 0.65 far cells (8 mm) of the truth up to ``d_outlier``.
  Beyond the far grid (more than 22 cm from the object): the lower bound below, which then is
  itself above ``d_outlier``, so eq. 5 saturates correctly.
* :func:`field_inside` — whether a point lies inside the object: the outward normals of the
  fine-cloud points stored at the near-grid node nearest it (a vote of its K closest) *and* the
  generalized winding number of the oriented cloud (the database's coarse cloud), tabulated at
  build time on a coarser grid over the near grid's box (``wind``, default 32³).
* :func:`field_nearest` — the accurate path (ICP correspondences, evaluation): the closest of
  the 6 × 8 candidate points stored at the 8 nodes around the query, i.e. a real cloud point and
  an upper bound of the distance; measured within 0.25 h of cKDTree over the 45 built-in
  objects, and exact in nearly all queries.

Lower bound outside a grid: let q be the projection of x on the grid box, δ = x − q, and m_i the
margin between the grid box and the cloud's bounding box on the side of axis i that x is beyond.
For any cloud point p, x_i − p_i = δ_i + (q_i − p_i) with both terms of one sign and
|q_i − p_i| ≥ m_i where δ_i ≠ 0, hence ``|x − p|² ≥ |δ|² + 2 Σ_i m_i |δ_i| + d(q)²``, and any
lower bound of d(q) may be used on the right.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from .vec import sq_distances


K_CLOSEST = 6
# a point's share of the surface for the winding number: π r² / k over its k nearest neighbours
WIND_AREA_K = 8
# the winding number's kernel 1/r³ is cut off below this distance (m): nearer a node than this,
# the sum is dominated by one point, and the vote decides there anyway (field_inside)
_WIND_R_MIN = 5e-4


class DistanceField(NamedTuple):
    """One object's field, or a stack of them (leading object axis).

    dist: (G, G, G) float32 distance at the near-grid nodes, metres.
    closest: (G, G, G, K) uint16 or int32 indices of the K closest fine-cloud points of each node.
    origin: (3,) object-frame position of near-grid node (0, 0, 0).
    cell: () near-grid spacing h, metres.
    margin: (2, 3) distance from the cloud's bounding box to the near-grid box on the low and
      the high side of each axis, metres (at least the requested margin: the grid is a cube).
    far_dist: (Gf, Gf, Gf) float32 distance at the far-grid nodes.
    far_origin: (3,); far_cell: (); far_margin: (2, 3) — as above, for the far grid.
    wind: (Gw, Gw, Gw) float32 generalized winding number of an oriented sample of the surface
      (the database's coarse cloud) at Gw³ nodes
      spanning the near grid's box (its spacing is cell · (G − 1) / (Gw − 1)); 1 inside a closed
      surface, 0 outside (:func:`winding_numbers`). A field built without an oriented cloud
      (``wind_cloud``; the part patches, which enclose nothing) has ones at 2³ nodes: its inside
      test is the vote alone.
    """

    dist: jax.Array
    closest: jax.Array
    origin: jax.Array
    cell: jax.Array
    margin: jax.Array
    far_dist: jax.Array
    far_origin: jax.Array
    far_cell: jax.Array
    far_margin: jax.Array
    wind: jax.Array


def _grid(lo, hi, resolution, margin):
    centre = (lo + hi) / 2
    side = float(np.max(hi - lo)) + 2 * margin
    h = side / (resolution - 1)
    origin = centre - side / 2
    m = np.stack([lo - origin, origin + side - hi]).clip(0.0)        # (2, 3) per-side margins
    ax = [origin[i] + h * np.arange(resolution) for i in range(3)]
    nodes = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    return nodes, origin.astype(np.float32), np.float32(h), m.astype(np.float32)


def point_areas(cloud: np.ndarray, k: int = WIND_AREA_K) -> np.ndarray:
    """Each point's share of the sampled surface, (N,): π r_k² / k with r_k the distance to its
    k-th nearest neighbour (k points on a disc of radius r_k of a uniformly sampled surface)."""
    cloud = np.asarray(cloud, np.float64)
    k = min(k, len(cloud) - 1)
    if k < 1:
        return np.full(len(cloud), np.pi * 1e-6)        # one point: a 1 mm disc, it encloses nothing
    r = cKDTree(cloud).query(cloud, k=k + 1, workers=-1)[0][:, -1]
    return np.pi * r * r / k


@jax.jit
def _winding_block(q: jax.Array, points: jax.Array, area_normals: jax.Array) -> jax.Array:
    """w(q) = Σ_i a_i n_i · (p_i − q) / (4π |p_i − q|³) of a block of queries q (M, 3), (M,).

    Per coordinate, not over a trailing axis of 3 (geometry.vec: it vectorises; 670 M pairs/s
    on the 2-core CPU, 30× the per-query form)."""
    d = [points[None, :, i] - q[:, i, None] for i in range(3)]                # (M, N) each
    r2 = jnp.maximum(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], _WIND_R_MIN ** 2)
    num = d[0] * area_normals[None, :, 0] + d[1] * area_normals[None, :, 1] + d[2] * area_normals[None, :, 2]
    return jnp.sum(num * jax.lax.rsqrt(r2) ** 3, 1) / (4.0 * jnp.pi)


def winding_numbers(points: np.ndarray, normals: np.ndarray, queries: np.ndarray,
                    areas: np.ndarray | None = None) -> np.ndarray:
    """Generalized winding number of an oriented point cloud at ``queries`` (NumPy in and out):
    the solid angle the sampled surface subtends at each query, over 4π, with each point a
    dipole of its area along its outward normal (the surface integral of the double layer,
    discretised by the points). About 1 inside a closed surface and 0 outside it, and, unlike a
    local test, right in a cavity open to the outside (a glass's bowl: the bowl's inner and
    outer walls cancel) and deep inside thin parts. Where the scan never saw a surface (the
    inside of a bent pipe) it cannot tell the cavity from solid.

    Args:
      points, normals: (N, 3) the cloud and its unit outward normals.
      queries: (M, 3).
      areas: (N,) each point's share of the surface; default :func:`point_areas`.
    """
    points = np.asarray(points, np.float64)
    a = point_areas(points) if areas is None else np.asarray(areas, np.float64)
    # padded to a multiple of 4,096 points (zero area: no contribution): one program per size
    # bucket, not one per object
    n = len(points)
    cap = -(-n // 4096) * 4096
    pts = np.zeros((cap, 3), np.float32)
    an = np.zeros((cap, 3), np.float32)
    pts[:n] = points
    an[:n] = np.asarray(normals, np.float64) * a[:, None]
    q = np.asarray(queries, np.float32).reshape(-1, 3)
    m = len(q)
    q = np.pad(q, ((0, -m % 1024), (0, 0)))
    pts, an = jnp.asarray(pts), jnp.asarray(an)
    # blocks of 1,024 queries: one program per point bucket, and (M, N) temporaries of 100 MB
    # each at 24k points
    w = [np.asarray(_winding_block(jnp.asarray(q[s:s + 1024]), pts, an)) for s in range(0, len(q), 1024)]
    return np.concatenate(w)[:m].astype(np.float64)


def build_distance_field(cloud: np.ndarray, resolution: int = 64, margin: float = 0.02,
                         far_resolution: int = 48, far_margin: float = 0.22,
                         wind_cloud: tuple[np.ndarray, np.ndarray] | None = None,
                         wind_resolution: int = 32) -> DistanceField:
    """Exact node distances with a cKDTree (NumPy in, NumPy arrays out).

    Args:
      cloud: (N, 3) fine surface cloud in the object frame.
      resolution, margin: near-grid nodes per axis and reach beyond the cloud's box (metres).
      far_resolution, far_margin: the same for the far grid.
      wind_cloud: ``(points, normals)``, an oriented sample of the same surface (the fine cloud,
        or a sparser one: the database passes its coarse cloud, 4.5 mm, for a third of the
        cost and the same inside test, measured; near the surface, where the two would
        differ, the vote is the sharper test), for the
        winding-number table ``wind`` (:func:`winding_numbers`) at ``wind_resolution``³ nodes
        over the near grid's box. Without it ``wind`` is ones (2³) and :func:`field_inside` is
        the normals' vote alone.
    """
    cloud = np.asarray(cloud, np.float64)
    if len(cloud) == 0:
        raise ValueError("cannot build a distance field of an empty cloud")
    if resolution < 2 or far_resolution < 2 or wind_resolution < 2:
        raise ValueError("grid resolutions must be at least 2 nodes per axis")
    if wind_cloud is not None and (np.ndim(wind_cloud[0]) != 2 or np.shape(wind_cloud[0])[1:] != (3,)
                                   or np.shape(wind_cloud[1]) != np.shape(wind_cloud[0]) or not len(wind_cloud[0])):
        raise ValueError("wind_cloud: expected (points, normals), both (N, 3) with N ≥ 1, got shapes "
                         f"{np.shape(wind_cloud[0])} and {np.shape(wind_cloud[1])}")
    tree = cKDTree(cloud)
    lo, hi = cloud.min(0), cloud.max(0)
    k = min(K_CLOSEST, len(cloud))
    nodes, origin, h, m = _grid(lo, hi, resolution, margin)
    dist, idx = tree.query(nodes, k=k, workers=-1)
    dist, idx = dist.reshape(len(nodes), k), idx.reshape(len(nodes), k)
    if k < K_CLOSEST:
        idx = np.pad(idx, ((0, 0), (0, K_CLOSEST - k)), mode="edge")
    shape = (resolution,) * 3
    fnodes, forigin, fh, fm = _grid(lo, hi, far_resolution, far_margin)
    fdist = tree.query(fnodes, workers=-1)[0]
    idx_dtype = np.uint16 if len(cloud) < np.iinfo(np.uint16).max else np.int32
    if wind_cloud is None:
        wind = np.ones((2, 2, 2), np.float32)
    else:
        wnodes = _grid(lo, hi, wind_resolution, margin)[0]             # the near grid's box
        wind = winding_numbers(*wind_cloud, wnodes).reshape((wind_resolution,) * 3).astype(np.float32)
    return DistanceField(dist[:, 0].reshape(shape).astype(np.float32),
                         idx.reshape(shape + (K_CLOSEST,)).astype(idx_dtype), origin, h, m,
                         fdist.reshape((far_resolution,) * 3).astype(np.float32), forigin, fh, fm, wind)


def _safe_sqrt(x: jax.Array) -> jax.Array:
    """sqrt with a finite gradient at 0 (double where)."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def _flat_index(grid: jax.Array, obj, i, j, k):
    """The row of node (i, j, k) (of object ``obj`` in a stack) in the grid flattened over its
    three node axes (and the object axis), and that flattened grid.

    One gather from the flattened grid ran 2.7× faster on the CPU than the 4-D gather
    ``grid[obj, i, j, k]`` (1.4× at LLVM level 0). The callers clip i, j, k into the grid; ``obj``
    gets the stacked gather's semantics (negative from the end, clamped into the stack)."""
    if obj is None:
        (a, b, c), lead = grid.shape[:3], 0
        trail = grid.shape[3:]
    else:
        n, a, b, c = grid.shape[:4]
        trail = grid.shape[4:]
        o = jnp.asarray(obj, jnp.int32)
        lead = jnp.clip(jnp.where(o < 0, o + n, o), 0, n - 1) * a
    return ((lead + i) * b + j) * c + k, grid.reshape((-1,) + trail)


def _at(grid: jax.Array, obj, i, j, k):
    """grid[i, j, k] of one field, or grid[obj, i, j, k] of a stack: one gather either way."""
    row, flat = _flat_index(grid, obj, i, j, k)
    return flat[row]


def _corners(grid: jax.Array, obj, i0: jax.Array):
    """The values (8, ...) of the 8 nodes i0 + _CORNERS: one gather at constant offsets."""
    row, flat = _flat_index(grid, obj, i0[0], i0[1], i0[2])
    _, b, c = grid.shape[:3] if obj is None else grid.shape[1:4]
    return flat[row + (_CORNERS[:, 0] * b + _CORNERS[:, 1]) * c + _CORNERS[:, 2]]


def _leaf(a: jax.Array, obj):
    return a if obj is None else a[obj]


_CORNERS = np.array([[dx, dy, dz] for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)], np.int32)   # (8, 3)
_CX, _CY, _CZ = (_CORNERS[:, i] == 1 for i in range(3))


def trilinear(grid: jax.Array, u: jax.Array, obj=None, cell=None):
    """Trilinear interpolation at continuous node coordinates u in [0, G-1] (one gather of the
    8 corner nodes: one gather keeps the program small, which matters because runs evaluate
    fields at dozens of call sites).

    With ``cell`` also returns the Lipschitz lower bound max_c (d(c) − |x − c|) over the 8
    corners c, which holds for any distance function with exact node values.
    """
    g = grid.shape[-1]
    i0 = jnp.clip(jnp.floor(u), 0, g - 2).astype(jnp.int32)
    f = u - i0
    node = _corners(grid, obj, i0)                                       # (8,)
    # per axis, not a product or sum over a trailing axis of 3 (geometry.vec: it vectorises)
    fx, fy, fz = f[0], f[1], f[2]
    w = (jnp.where(_CX, fx, 1.0 - fx) * jnp.where(_CY, fy, 1.0 - fy)
         * jnp.where(_CZ, fz, 1.0 - fz))                                # (8,)
    val = jnp.sum(w * node)
    if cell is None:
        return val
    off2 = ((fx - _CORNERS[:, 0]) * cell) ** 2 + ((fy - _CORNERS[:, 1]) * cell) ** 2 \
        + ((fz - _CORNERS[:, 2]) * cell) ** 2                            # (8,)
    lower = jnp.max(node - _safe_sqrt(off2))
    return val, jnp.maximum(lower, 0.0)


def _project(p, origin, cell, g):
    """Node coordinates of p clamped into the grid, and the offset δ = p − q in metres."""
    u = (p - origin) / cell
    uq = jnp.clip(u, 0.0, g - 1.0)
    return uq, (u - uq) * cell


def _outside_bound(delta, margin, lower_q):
    d2 = jnp.sum(delta * delta)
    m = jnp.where(delta < 0, margin[0], margin[1])                  # the side that was crossed
    return _safe_sqrt(d2 + 2.0 * jnp.sum(m * jnp.abs(delta)) + lower_q * lower_q), d2 > 0


def field_distance(field: DistanceField, p: jax.Array, obj: jax.Array | int | None = None) -> jax.Array:
    """Distance from one point p (3,) in the object frame to the object's fine cloud, ().

    Trilinear inside the near grid; a lower bound outside it (see the module docstring).

    Args:
      field: one object's field, or a stack (O, ...) together with ``obj``.
      obj: object id into a stacked field (may be traced). Index through this argument rather
        than slicing the stack: under ``vmap`` a slice would copy a whole grid per point.
    """
    cell = _leaf(field.cell, obj)
    uq, delta = _project(p, _leaf(field.origin, obj), cell, field.dist.shape[-1])
    d_near, lower_q = trilinear(field.dist, uq, obj, cell)
    far_cell = _leaf(field.far_cell, obj)
    fq, fdelta = _project(p, _leaf(field.far_origin, obj), far_cell, field.far_dist.shape[-1])
    _, lower_far = trilinear(field.far_dist, fq, obj, far_cell)
    d_beyond, beyond = _outside_bound(fdelta, _leaf(field.far_margin, obj), lower_far)
    # Between the grids take the larger of two lower bounds: the far grid's, and the near
    # grid's outside bound (tighter just outside the near grid).
    d_near_bound, outside = _outside_bound(delta, _leaf(field.margin, obj), lower_q)
    between = jnp.maximum(lower_far, d_near_bound)
    return jnp.where(outside, jnp.where(beyond, d_beyond, between), d_near)


def field_nearest(field: DistanceField, cloud: jax.Array, p: jax.Array,
                  obj: jax.Array | int | None = None):
    """Closest stored candidate point to p: ``(distance, index into cloud)``.

    The candidates are the K closest cloud points of each of the 8 near-grid nodes around p
    (p clamped into the grid). The distance is to a real cloud point, so it is an upper bound;
    inside the grid it is within 0.25 h of the exact nearest-neighbour distance (measured).

    Args:
      cloud: (N, 3) the fine cloud the field was built from, or (O, N, 3) with ``obj``.
      obj: object id into stacked ``field`` and ``cloud`` (may be traced).
    """
    g = field.dist.shape[-1]
    uq, _ = _project(p, _leaf(field.origin, obj), _leaf(field.cell, obj), g)
    i0 = jnp.clip(jnp.floor(uq), 0, g - 2).astype(jnp.int32)
    cand = _corners(field.closest, obj, i0).reshape(-1).astype(jnp.int32)
    pts = cloud[cand] if obj is None else cloud[obj, cand]
    d2 = sq_distances(p[None], pts)[0]
    j = jnp.argmin(d2)                                   # sqrt is monotonic: one, of the nearest
    return _safe_sqrt(d2[j]), cand[j]


def _node_candidates(field: DistanceField, p: jax.Array, obj):
    """p's node coordinates u (3,) and the K cloud indices (K,) int32 stored at the near-grid
    node nearest p (clamped into the grid)."""
    g = field.dist.shape[-1]
    u = (p - _leaf(field.origin, obj)) / _leaf(field.cell, obj)
    i = jnp.clip(jnp.round(u), 0, g - 1).astype(jnp.int32)
    return u, _at(field.closest, obj, i[0], i[1], i[2]).astype(jnp.int32)


def field_surfel_distance(field: DistanceField, cloud: jax.Array, normals: jax.Array, p: jax.Array,
                          radius, obj: jax.Array | int | None = None) -> jax.Array:
    """Distance from one point p (3,, object frame) to the *surface* the fine cloud samples, ().

    :func:`field_distance` is the distance to the cloud's points, interpolated between nodes:
    a point on the true surface between stored points reads 0.96-2.42 mm (trimmed RMS over 2,048
    surface samples per paper45 object, median 1.29 mm; ``experiments/open_set_floor.py``),
    half of it the gap to the nearest stored point and half the interpolation of a kinked
    function. Here each stored point stands for a disk (a *surfel*) of ``radius`` in its
    tangent plane, and the distance is to the nearest point's disk:
    ``sqrt((n·δ)² + max(0, |δ_t| − radius)²)``, δ = p − q, q the nearest of the K points stored
    at the near-grid node nearest p (as :func:`field_inside` reads them: 6 candidates, not
    :func:`field_nearest`'s 48, the same floors on the six objects measured and a fraction of
    the gathers) and n its outward normal, δ_t the tangential part of δ. On the
    surface that is the point-to-plane distance (0.06 mm median of the same samples); off it,
    the distance to a disk, never more than to q. The result is the smaller of this and
    :func:`field_distance`, so that where the nearest candidate is far (outside the near grid,
    whose edge node it then reads) the field's bounds still hold. ``radius`` may be traced
    (about half the stored points' spacing; beyond it a point is charged as off the surface).
    An addition to the paper, whose eq. 5 reads a k-d tree's point distances.

    Args:
      cloud, normals: (N, 3) the fine cloud and its outward normals, or (O, N, 3) with ``obj``.
    """
    d_field = field_distance(field, p, obj)
    _, cand = _node_candidates(field, p, obj)
    pts = cloud[cand] if obj is None else cloud[obj, cand]
    k = jnp.argmin(sq_distances(p[None], pts)[0])
    n = normals[cand[k]] if obj is None else normals[obj, cand[k]]
    delta = p - pts[k]
    dn = jnp.dot(delta, n)
    t = _safe_sqrt(jnp.maximum(jnp.dot(delta, delta) - dn * dn, 0.0))
    gap = jnp.maximum(t - radius, 0.0)
    return jnp.minimum(d_field, _safe_sqrt(dn * dn + gap * gap))


def field_inside(field: DistanceField, cloud: jax.Array, normals: jax.Array, p: jax.Array,
                 obj: jax.Array | int | None = None) -> jax.Array:
    """Whether one point p (3,, object frame) lies inside the object, (): both tests agree,

    * the **vote**: a majority of the K fine-cloud points stored at the near-grid node nearest p
      has p behind its outward normal, (p − q)·n < 0 (a vote, not one point: at an edge or a thin
      wall the nearest point's normal alone may face away). Local, so wrong in a cavity that
      is open to the outside: in a glass's bowl, 1 cm and more above its bottom, it says inside;
    * the **winding number** of the oriented cloud (``field.wind``, trilinear), above ½.
      Global, so right in such a cavity, but smooth: within about a wind cell of the surface
      the vote is the sharper of the two.

    Outside the near grid (beyond the cloud's box and margin) p is outside. Measured over the 45
    built-in objects (4,000 uniform points each in the near box, those ≥ 5 mm from the surface,
    trimesh's inside test as the truth): the vote alone calls 279 outside points inside
    (martini glass 115, pipe elbow 59, star prism 42, pitcher 28), both tests 84 (pipe elbow 59,
    pitcher 25: cavities the scanner never saw into, which no test of the scan can tell) and
    2 inside points outside; a wrong "inside" is the costly error (eq. 9/10 then charge the
    true pose for free space). Nearer the surface than about a cell h, eq. 9 charges a point
    about as much whichever side it is on.

    Args:
      cloud, normals: (N, 3) the fine cloud the field was built from and its outward normals,
        or (O, N, 3) with ``obj``.
    """
    g = field.dist.shape[-1]
    u, cand = _node_candidates(field, p, obj)
    in_grid = jnp.all((u >= 0.0) & (u <= g - 1.0))
    q = cloud[cand] if obj is None else cloud[obj, cand]
    n = normals[cand] if obj is None else normals[obj, cand]
    behind = jnp.sum(((p - q) * n).sum(-1) < 0.0)
    gw = field.wind.shape[-1]
    uw = jnp.clip(u * ((gw - 1) / (g - 1)), 0.0, gw - 1.0)            # the wind grid spans the same box
    wound = trilinear(field.wind, uw, obj) > 0.5
    return in_grid & (2 * behind > cand.shape[0]) & wound


def select(fields: DistanceField, obj: jax.Array | int) -> DistanceField:
    """The field of object ``obj`` from a stacked (O, ...) field.

    For one object at a time; inside ``vmap`` pass ``obj=`` to the lookups instead.
    """
    return jax.tree_util.tree_map(lambda a: a[obj], fields)
