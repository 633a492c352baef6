"""PFH and Spin Images in JAX, for the feature comparison of Appendix A (Fig. A1).

FPFH (:mod:`.fpfh`) is the feature the pipeline uses; these two are the alternatives the paper
compares it with, with the default parameters it quotes (those of the Point Cloud Library):

* **PFH** (Rusu et al., 2008), 125 bins: over *all* pairs of the neighbourhood {p} ∪ N(p), the
  pair features (θ, α, φ) of :func:`~tactile_jax.geometry.fpfh.pair_features` are each split
  into 5 bins (θ over [−π, π], α and φ over [−1, 1]) and counted jointly, bin θ + 5 α + 25 φ; the
  histogram sums to 100 (all zeros without a valid pair).
* **Spin Image** (Johnson and Hebert, 1999), 153 bins: image width 8 and support angle 0 (every
  neighbour is used). A neighbour x of the oriented point (p, n) has the cylindrical coordinates
  β = n·(x − p) and a = √(|x − p|² − β²); with the support radius r these map to a ∈ [0, r]
  → 9 columns and β ∈ [−r, r] → 17 rows, and each neighbour is spread over its four nearest bins
  bilinearly. The image sums to 1 (zeros without neighbours).

Both take fixed-size neighbourhoods (N, K) with validity masks, like FPFH. NumPy references live
in :mod:`tactile_jax.geometry.reference`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .fpfh import pair_features

PFH_BINS = 5
PFH_DIM = PFH_BINS ** 3
SPIN_WIDTH = 8
SPIN_DIM = (SPIN_WIDTH + 1) * (2 * SPIN_WIDTH + 1)


def _bin5(x, lo, hi):
    return jnp.clip(jnp.floor((x - lo) / (hi - lo) * PFH_BINS), 0, PFH_BINS - 1).astype(jnp.int32)


@jax.jit
def pfh(points: jax.Array, normals: jax.Array, nbr_idx: jax.Array, nbr_valid: jax.Array) -> jax.Array:
    """PFH descriptors (Q, 125) of the Q query neighbourhoods.

    Args:
      points, normals: (N, 3) the cloud and its unit normals.
      nbr_idx, nbr_valid: (Q, K) each query point's index first, then its neighbours (the
        query's own entry must be valid); all pairs of the valid entries are counted.
    """
    K = nbr_idx.shape[1]
    iu, ju = (jnp.asarray(a) for a in np.triu_indices(K, 1))

    def one(idx, valid):
        p, n = points[idx], normals[idx]
        th, al, ph, ok = jax.vmap(pair_features)(p[iu], n[iu], p[ju], n[ju])
        w = (ok & valid[iu] & valid[ju]).astype(points.dtype)
        b = _bin5(th, -jnp.pi, jnp.pi) + PFH_BINS * _bin5(al, -1.0, 1.0) + PFH_BINS ** 2 * _bin5(ph, -1.0, 1.0)
        h = jnp.zeros(PFH_DIM, points.dtype).at[b].add(w)
        s = jnp.sum(h)
        return jnp.where(s > 0, h * (100.0 / jnp.where(s > 0, s, 1.0)), 0.0)

    return jax.vmap(one)(nbr_idx, nbr_valid)


@jax.jit
def spin_image(points: jax.Array, normals: jax.Array, query: jax.Array, nbr_idx: jax.Array,
               nbr_valid: jax.Array, radius: float | jax.Array) -> jax.Array:
    """Spin images (Q, 153) of the query points.

    Args:
      points, normals: (N, 3); query: (Q,) indices of the oriented points;
      nbr_idx, nbr_valid: (Q, K) their neighbours within ``radius`` (the support radius).
    """
    W = SPIN_WIDTH

    def one(q, idx, valid):
        p, n = points[q], normals[q]
        d = points[idx] - p                                             # (K, 3)
        beta = d @ n
        a = jnp.sqrt(jnp.maximum(jnp.sum(d * d, -1) - beta * beta, 0.0))
        ok = valid & (a <= radius) & (jnp.abs(beta) <= radius)
        u = a / radius * W                                              # [0, W]
        v = (beta / radius + 1.0) * W                                   # [0, 2W]
        iu = jnp.clip(jnp.floor(u), 0, W - 1).astype(jnp.int32)
        iv = jnp.clip(jnp.floor(v), 0, 2 * W - 1).astype(jnp.int32)
        fu, fv = u - iu, v - iv
        w = ok.astype(points.dtype)
        img = jnp.zeros((W + 1, 2 * W + 1), points.dtype)
        img = img.at[iu, iv].add(w * (1 - fu) * (1 - fv))
        img = img.at[iu + 1, iv].add(w * fu * (1 - fv))
        img = img.at[iu, iv + 1].add(w * (1 - fu) * fv)
        img = img.at[iu + 1, iv + 1].add(w * fu * fv)
        s = jnp.sum(img)
        return jnp.where(s > 0, img / jnp.where(s > 0, s, 1.0), 0.0).ravel()

    return jax.vmap(one)(query, nbr_idx, nbr_valid)
