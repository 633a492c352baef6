"""Fast Point Feature Histograms (FPFH, 33 bins) in JAX, over fixed-size neighbourhoods.

Definition (Rusu et al., 2009, ref. [45] of the paper), as implemented here:

* **Pair features.** For a point pair (p_i, n_i), (p_j, n_j) with d = p_j - p_i, the *source* is the
  point whose normal makes the smaller angle with the line through both (|n·d̂| larger); if that
  is p_j the roles swap and d̂ flips. With the source (p_s, n_s) and target (p_t, n_t), the
  Darboux frame is u = n_s, v = (d̂ × u)/|d̂ × u|, w = u × v, and

      θ = atan2(w·n_t, u·n_t) ∈ [-π, π],   α = v·n_t ∈ [-1, 1],   φ = u·d̂ ∈ [-1, 1].

  Degenerate pairs (coincident points, or d̂ parallel to n_s) are skipped.
* **SPFH(p)**: three 11-bin histograms of θ, α and φ over the pairs (p, neighbour), each
  normalised to sum to 100.
* **FPFH(p) = SPFH(p) + (1/k) Σ_j (1/ω_j) SPFH(p_j)** over the k neighbours p_j at distance ω_j;
  the weighted sum is renormalised to 100 per sub-histogram before it is added, and the final
  descriptor is renormalised to 100 per sub-histogram, so every descriptor has the same scale
  (each 11-bin block sums to 100; a point with no valid pair gets all zeros).

The paper computes features with a 10 mm radius on normals estimated with 7 mm (§6.1.4).
A NumPy reference lives in :mod:`tactile_jax.geometry.reference` for testing.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

N_BINS = 11
FPFH_DIM = 3 * N_BINS


def pair_features(p_i, n_i, p_j, n_j):
    """(θ, α, φ, ok) of one point pair; ``ok`` is False for degenerate pairs."""
    d = p_j - p_i
    dist = jnp.sqrt(jnp.sum(d * d))
    ok_d = dist > 1e-9
    dn = d / jnp.where(ok_d, dist, 1.0)
    swap = jnp.abs(jnp.dot(n_i, dn)) < jnp.abs(jnp.dot(n_j, dn))
    u = jnp.where(swap, n_j, n_i)
    nt = jnp.where(swap, n_i, n_j)
    dn = jnp.where(swap, -dn, dn)
    v = jnp.cross(dn, u)
    vn = jnp.sqrt(jnp.sum(v * v))
    ok_v = vn > 1e-9
    v = v / jnp.where(ok_v, vn, 1.0)
    w = jnp.cross(u, v)
    theta = jnp.arctan2(jnp.dot(w, nt), jnp.dot(u, nt))
    alpha = jnp.dot(v, nt)
    phi = jnp.dot(u, dn)
    return theta, alpha, phi, ok_d & ok_v


def _bin(x, lo, hi):
    return jnp.clip(jnp.floor((x - lo) / (hi - lo) * N_BINS), 0, N_BINS - 1).astype(jnp.int32)


def _normalise_blocks(h, eps=1e-12):
    """Scale each 11-bin block of (..., 33) histograms to sum to 100 (zeros stay zeros)."""
    b = h.reshape(h.shape[:-1] + (3, N_BINS))
    s = jnp.sum(b, -1, keepdims=True)
    b = jnp.where(s > eps, b * (100.0 / jnp.where(s > eps, s, 1.0)), 0.0)
    return b.reshape(h.shape)


@jax.jit
def spfh(points, normals, nbr_idx, nbr_valid):
    """Simplified point feature histograms.

    Args:
      points, normals: (N, 3); nbr_idx, nbr_valid: (N, K) neighbourhoods without the point itself.
    Returns:
      (N, 33) histograms (θ, α, φ blocks), each block summing to 100 or all zero.
    """

    def one(p, n, idx, valid):
        th, al, ph, ok = jax.vmap(pair_features, (None, None, 0, 0))(p, n, points[idx], normals[idx])
        wgt = (ok & valid).astype(points.dtype)
        bins = jnp.stack([_bin(th, -jnp.pi, jnp.pi), N_BINS + _bin(al, -1.0, 1.0),
                          2 * N_BINS + _bin(ph, -1.0, 1.0)])          # (3, K)
        h = jnp.zeros(FPFH_DIM, points.dtype)
        h = h.at[bins.ravel()].add(jnp.tile(wgt, 3))
        return _normalise_blocks(h)

    return jax.vmap(one)(points, normals, nbr_idx, nbr_valid)


@jax.jit
def fpfh(points, normals, nbr_idx, nbr_valid):
    """FPFH descriptors, (N, 33); see the module docstring for the exact definition.

    Args:
      points, normals: (N, 3) with unit normals; padded points are fine as long as no valid
        neighbourhood entry points at them.
      nbr_idx, nbr_valid: (N, K) neighbourhoods without the point itself
        (:func:`~tactile_jax.geometry.neighbors.radius_neighbors`).
    """
    s = spfh(points, normals, nbr_idx, nbr_valid)
    d = jnp.linalg.norm(points[nbr_idx] - points[:, None, :], axis=-1)       # (N, K)
    ok = nbr_valid & (d > 1e-9)
    w = jnp.where(ok, 1.0 / jnp.where(ok, d, 1.0), 0.0)
    k = jnp.maximum(jnp.sum(ok, -1, keepdims=True), 1)
    neigh = jnp.einsum("nk,nkf->nf", w, s[nbr_idx]) / k
    return _normalise_blocks(s + _normalise_blocks(neigh))
