"""Surface normals by PCA over fixed-size radius neighbourhoods (jit, vmap-friendly).

The normal of a point is the eigenvector of the smallest eigenvalue of its neighbourhood's
covariance (the neighbourhood includes the point itself). The paper uses a 7 mm search radius
(§6.1.4). PCA leaves the sign open; :func:`orient_normals` flips each normal towards a reference
direction (the outward face normal seen by the laser scanner, or the sensel normal of a pad).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


@jax.jit
def estimate_normals(points: jax.Array, nbr_idx: jax.Array, nbr_valid: jax.Array):
    """PCA normals.

    Args:
      points: (N, 3); nbr_idx, nbr_valid: (N, K) neighbourhood (see :mod:`.neighbors`),
        *including* the point itself or not — the point is always added.
    Returns:
      normals: (N, 3) unit normals (arbitrary sign); ok: (N,) bool, False where fewer than
      three points make the neighbourhood (the normal is then +z).
    """

    def one(p, idx, valid):
        q = jnp.concatenate([p[None], points[idx]], 0)               # (K+1, 3)
        w = jnp.concatenate([jnp.ones(1), valid.astype(p.dtype)])
        n = jnp.sum(w)
        mean = jnp.sum(q * w[:, None], 0) / n
        dq = (q - mean) * w[:, None]
        cov = dq.T @ dq / n
        _, vecs = jnp.linalg.eigh(cov)
        ok = n >= 3
        return jnp.where(ok, vecs[:, 0], jnp.array([0.0, 0.0, 1.0], p.dtype)), ok

    return jax.vmap(one)(points, nbr_idx, nbr_valid)


@jax.jit
def orient_normals(normals: jax.Array, reference: jax.Array) -> jax.Array:
    """Flip (N, 3) normals so that each has a non-negative dot product with its (N, 3) reference."""
    s = jnp.where(jnp.sum(normals * reference, -1, keepdims=True) < 0, -1.0, 1.0)
    return normals * s
