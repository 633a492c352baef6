"""Cumulative edges split at corners into straight or smoothly curved segments (fixed shapes).

Edge following merges every new edge point that lies within ``merge_dist`` of a cumulative edge
into it (§5.1.2), so the edges of a box that meet at corners end up as one label: all 12 edges of
a cube, about 1 m of edge. A part made of that label (§5.2) is most of the object, and a region
seen in a few steps covers a percent of it. The paper's 64 parts over 20 objects point to parts of
about one edge or rim each. This module splits each label at its corners, identically in the
part-database scan and in a recognition run:

1. Each edge point gets the principal direction ``v_i`` and the linearity
   ``λ₁ / (λ₁ + λ₂ + λ₃)`` of the covariance of the same-label points within ``radius``.
   Points near a corner see two arms and have a low linearity.
2. Two points are linked when they share a label, lie within ``link`` of each other, and
   either both are linear (linearity ≥ ``min_linearity``) with directions less than
   ``max_angle`` apart (undirected: ``|v_i · v_j| ≥ cos max_angle``), or neither is linear. A
   circular rim stays one segment, because its direction turns slowly; a corner cuts it, because
   the points around it are not linear. Edge points that are nowhere line-like (a rounded rim
   the detector smears into a band a centimetre wide, as on the pitcher) stay one blob segment,
   as edge following merged them.
3. The segments are the connected components of the links, found by min-index propagation with
   pointer jumping in a ``lax.while_loop``. A segment's id is the smallest index of its points,
   so it stays the same while points are added, as long as no point with a smaller index joins.
   Line segments with fewer than ``min_points`` points and blobs with fewer than
   ``min_blob_points`` (the points around a box's corner) get -1.

The NumPy/SciPy oracle in the tests builds the same links and uses
``scipy.sparse.csgraph.connected_components``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ..config import param_tree
from ..geometry.vec import sq_distances


@param_tree
@dataclass(frozen=True)
class EdgeSplitParams:
    """enabled: split at corners (False: a segment is a whole label, as edge following merged it).
    radius: neighbourhood of the direction fit (m); link: points closer than this connect (m),
    a little more than the spacing of cumulative edge points; max_angle: largest direction change
    between linked points (rad); min_linearity: λ₁ / trace below this is not line-like;
    min_points: smaller line segments are dropped; min_blob_points: the same for segments of
    points that are not line-like (the few points around a box's corner are dropped, a band
    of edge points along a rounded rim is kept)."""

    enabled: bool = True
    radius: float = 0.008
    link: float = 0.004
    max_angle: float = 0.436                 # 25°
    min_linearity: float = 0.9
    min_points: int = 6
    min_blob_points: int = 24

    def __post_init__(self):
        for name in ("radius", "link"):
            if not getattr(self, name) > 0:
                raise ValueError(f"split.{name} must be > 0 (metres), got {getattr(self, name)}")
        if not 0 < self.max_angle < math.pi / 2:
            raise ValueError(f"split.max_angle must be in (0, π/2) rad, got {self.max_angle}")
        if not 0 < self.min_linearity <= 1:
            raise ValueError(f"split.min_linearity must be in (0, 1], got {self.min_linearity}")
        if self.min_points < 1 or self.min_blob_points < 1:
            raise ValueError(f"split.min_points and split.min_blob_points must be ≥ 1, got "
                             f"{self.min_points}, {self.min_blob_points}")


def _pairs(points: jax.Array, label: jax.Array):
    """Squared distances (C, C) and the same-label mask (C, C) of valid slots."""
    ok = label >= 0
    d2 = sq_distances(points, points)
    return d2, (label[:, None] == label[None]) & ok[:, None] & ok[None]


def local_directions(points: jax.Array, label: jax.Array, radius: float, n_iter: int = 12, pairs=None):
    """Principal direction (C, 3) and linearity (C,) of each point's same-label neighbourhood.

    points: (C, 3); label: (C,) int32, -1 for an empty slot (its outputs are zeros). pairs: the
    ``(d2, same)`` of :func:`_pairs` if the caller has them already.
    """
    ok = label >= 0
    d2, same = _pairs(points, label) if pairs is None else pairs
    nb = ((d2 < radius ** 2) & same).astype(points.dtype)
    n = jnp.maximum(nb.sum(1), 1.0)
    # raw second moments, taken about the centroid of all points so that float32 keeps ~1e-10 m²
    c = jnp.sum(jnp.where(ok[:, None], points, 0.0), 0) / jnp.maximum(ok.sum(), 1)
    p = points - c
    hi = jax.lax.Precision.HIGHEST                                      # no TF32 on GPUs
    mu = jnp.matmul(nb, p, precision=hi) / n[:, None]
    outer = (p[:, :, None] * p[:, None, :]).reshape(-1, 9)
    s2 = jnp.matmul(nb, outer, precision=hi).reshape(-1, 3, 3) / n[:, None, None]
    cov = s2 - mu[:, :, None] * mu[:, None, :]
    cov = 0.5 * (cov + jnp.swapaxes(cov, 1, 2))
    tr = jnp.trace(cov, axis1=1, axis2=2)
    # power iteration from the covariance's largest column (never orthogonal to the top axis
    # unless the matrix is zero)
    col = jnp.argmax(jnp.sum(cov ** 2, 1), axis=1)
    v0 = jnp.take_along_axis(cov, col[:, None, None].repeat(3, 1), axis=2)[..., 0]
    v0 = jnp.where(jnp.sum(v0 ** 2, -1, keepdims=True) > 0, v0, jnp.array([1.0, 0.0, 0.0]))

    def it(v, _):
        w = jnp.einsum("cij,cj->ci", cov, v)
        nrm = jnp.sqrt(jnp.sum(w ** 2, -1, keepdims=True))
        return jnp.where(nrm > 1e-20, w / jnp.where(nrm > 1e-20, nrm, 1.0), v), None

    v, _ = jax.lax.scan(it, v0 / jnp.sqrt(jnp.sum(v0 ** 2, -1, keepdims=True)), None, length=n_iter)
    lam = jnp.einsum("ci,cij,cj->c", v, cov, v)
    lin = jnp.where(tr > 1e-14, lam / jnp.where(tr > 1e-14, tr, 1.0), 0.0)
    has_arm = nb.sum(1) >= 3                                            # a line needs a few points
    return jnp.where(ok[:, None], v, 0.0), jnp.where(ok & has_arm, lin, 0.0)


def split_at_corners(points: jax.Array, label: jax.Array, params: EdgeSplitParams = EdgeSplitParams()):
    """Segment ids (C,) int32 of cumulative edge points: the smallest point index of each segment,
    -1 for empty slots, corner points and segments under ``params.min_points``.

    points: (C, 3); label: (C,) int32 edge labels (-1: empty). Deterministic, fixed shapes; vmap
    over runs. With ``params.enabled`` False every label is one segment (its smallest index).
    """
    C = points.shape[0]
    ok = label >= 0
    d2, same = _pairs(points, label)
    idx = jnp.arange(C, dtype=jnp.int32)
    if params.enabled:
        v, lin = local_directions(points, label, params.radius, pairs=(d2, same))
        linear = ok & (lin >= params.min_linearity)
        aligned = jnp.abs(v @ v.T) >= jnp.cos(params.max_angle)
        near = same & (d2 < params.link ** 2)
        # lines join along their direction; points that are not line-like (a corner, or an edge
        # that a curved rim smears into a band) join each other, never a line
        adj = near & ((linear[:, None] & linear[None] & aligned) | (~linear[:, None] & ~linear[None]))
        active = ok
    else:
        adj, active = same, ok
    lab0 = jnp.where(active, idx, C)

    def cond(s):
        return s[1]

    def body(s):
        lab, _ = s
        m = jnp.min(jnp.where(adj, lab[None], C), axis=1)
        new = jnp.where(active, jnp.minimum(lab, m), C)
        new = jnp.where(active, new[jnp.clip(new, 0, C - 1)], C)      # pointer jumping
        return new, jnp.any(new != lab)

    lab, _ = jax.lax.while_loop(cond, body, (lab0, jnp.array(True)))
    counts = jax.ops.segment_sum(active.astype(jnp.int32), lab, num_segments=C + 1)
    n = counts[jnp.clip(lab, 0, C)]
    if params.enabled:
        # a segment is a line or a blob (its root's kind: a component has one kind)
        blob = ~linear[jnp.clip(lab, 0, C - 1)]
        keep = active & (n >= jnp.where(blob, params.min_blob_points, params.min_points))
    else:
        keep = active & (n >= params.min_points)
    return jnp.where(keep, lab, -1).astype(jnp.int32)
