"""Fixed-size radius neighbourhoods.

Every local feature in tactile-jax (normals, FPFH) consumes a neighbourhood as a fixed-size
``(N, K)`` index array plus a ``(N, K)`` validity mask: the K nearest points within a radius,
padded with the query's own index and ``mask=False``. Two producers fill the same layout:

* :func:`radius_neighbors` — brute force in JAX, jit-able, for the small clouds seen while
  estimating (tactile contact clouds of a few thousand points at most).
* :func:`radius_neighbors_kdtree` — SciPy cKDTree, for the large offline database clouds.

The brute force's pairwise kernel is :func:`~tactile_jax.geometry.vec.sq_distances`.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from .vec import sq_distances


@partial(jax.jit, static_argnames=("k", "include_self"))
def radius_neighbors(points: jax.Array, mask: jax.Array, radius: float | jax.Array, k: int,
                     include_self: bool = False, group: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """K nearest valid neighbours within ``radius`` of each point (brute force).

    Args:
      points: (N, 3); mask: (N,) bool validity of each point.
      radius: search radius in metres.
      k: neighbourhood capacity (static).
      include_self: whether a point is its own neighbour.
      group: optionally (N,) int, each point's group: neighbours come from its own group only
        (a fused tactile cloud's grasps, whose patches carry different wrist errors).
    Returns:
      idx: (N, k) int32 neighbour indices (own index where invalid); valid: (N, k) bool.
    """
    n = points.shape[0]
    k_eff = min(k, n)

    def one(i, p):
        d2 = sq_distances(p[None], points)[0]
        ok = mask & (d2 <= radius * radius)
        if group is not None:
            ok = ok & (group == group[i])
        if not include_self:
            ok = ok & (jnp.arange(n) != i)
        neg, idx = jax.lax.top_k(jnp.where(ok, -d2, -jnp.inf), k_eff)
        valid = jnp.isfinite(neg) & mask[i]
        idx = jnp.where(valid, idx, i).astype(jnp.int32)
        if k_eff < k:
            idx = jnp.pad(idx, (0, k - k_eff), constant_values=i)
            valid = jnp.pad(valid, (0, k - k_eff))
        return idx, valid

    return jax.lax.map(lambda a: one(*a), (jnp.arange(n), points), batch_size=512)


def radius_neighbors_kdtree(points: np.ndarray, radius: float, k: int,
                            include_self: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The same layout as :func:`radius_neighbors`, computed with a cKDTree (NumPy out)."""
    points = np.asarray(points, np.float64)
    n = len(points)
    extra = 0 if include_self else 1
    kk = min(k + extra, n)
    dist, idx = cKDTree(points).query(points, k=kk, distance_upper_bound=radius)
    dist, idx = dist.reshape(n, kk), idx.reshape(n, kk)
    own = np.arange(n)[:, None]
    valid = np.isfinite(dist) & (idx < n)
    if not include_self:
        valid &= idx != own
    # keep the k nearest valid entries in order
    order = np.argsort(~valid, axis=1, kind="stable")[:, :k]
    idx = np.take_along_axis(idx, order, 1)
    valid = np.take_along_axis(valid, order, 1)
    if idx.shape[1] < k:
        pad = k - idx.shape[1]
        idx = np.pad(idx, ((0, 0), (0, pad)))
        valid = np.pad(valid, ((0, 0), (0, pad)))
    idx = np.where(valid, idx, own).astype(np.int32)
    return idx, valid
