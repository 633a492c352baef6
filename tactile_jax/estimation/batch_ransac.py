"""Batch RANSAC database matching (§4.3.2) for one cumulative contact cloud; vmap over runs.

1. *Cloud features*: PCA normals (7 mm) and FPFH (10 mm) of every cloud point, by brute-force
   neighbourhoods in JAX. Tactile clouds carry no sensing direction, so normals are turned away
   from the cloud's centroid. A point is *interior* (not on a patch boundary) when its feature
   neighbourhood holds at least ``min_neighbors`` points and their centroid lies within
   ``boundary_offset · feature_radius`` of it.
2. *Triplet sampling*: three interior points, each at least ``min_spacing`` from the others (capped
   at 0.3 × the cloud's extent so a first small patch still yields triplets).
3. *Feature pruning*: the W nearest rows of the cumulative feature index (exact ``top_k``).
4. *Triplet registration*, R times per triplet: one candidate from each pruned set, from the same
   object, with inter-point distances within ``dist_tol`` of the cloud triplet's; the first is drawn
   uniformly, the others uniformly among the consistent ones. The pose is a closed-form Kabsch.
5. *Match evaluation*: eq. 5-6 (:func:`~tactile_jax.estimation.likelihood.log_contact_likelihood`)
   on up to ``eval_points`` random valid cloud points; the best of the N·R hypotheses is the match.
   The ``refine_top`` best are first polished by ICP and re-scored (an addition to the paper: a
   triplet of 4.5 mm coarse points fixes the pose only to a few millimetres).

Hypotheses are ``(obj, T_world_obj)``; masked ones carry ``log_w = −inf``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..geometry.fpfh import fpfh
from ..geometry.neighbors import radius_neighbors
from ..geometry.normals import estimate_normals, orient_normals
from .icp import icp
from .likelihood import log_contact_likelihood
from .se3 import kabsch


@dataclass(frozen=True)
class RansacParams:
    """Static parameters of Batch RANSAC (the paper's names where it has them).

    n_triplets: N; n_registrations: R; w_prune: W (3000); d_outlier: eq. 5 (20 cm).
    min_spacing: least distance between triplet points; dist_tol: tolerance on the database
    triplet's inter-point distances. normal_radius, feature_radius: as the database (7, 10 mm).
    eval_points: cloud points each hypothesis is scored on. triplet_batch: triplets registered
    at once (memory: triplet_batch × R × W masks). refine_top: best hypotheses polished by ICP
    (point-to-plane, ``refine_iter`` iterations) and re-scored; 0 turns it off (the paper's
    plain Batch RANSAC).
    """

    n_triplets: int = 15
    n_registrations: int = 200
    w_prune: int = 3000
    d_outlier: float = 0.2
    min_spacing: float = 0.02
    dist_tol: float = 0.006
    normal_radius: float = 0.007
    feature_radius: float = 0.010
    k_neighbors: int = 32
    min_neighbors: int = 6
    boundary_offset: float = 0.35
    eval_points: int = 512
    triplet_batch: int = 4
    refine_top: int = 16
    refine_iter: int = 15


#: The paper's cases a-d of Fig. 13: (N, R).
PAPER_CASES = {"a": (15, 200), "b": (50, 200), "c": (50, 500), "d": (100, 1000)}


class CloudFeatures(NamedTuple):
    """normals: (M, 3); features: (M, 33); interior: (M,) bool."""

    normals: jax.Array
    features: jax.Array
    interior: jax.Array


class Hypotheses(NamedTuple):
    """obj: (H,) int32; T_world_obj: (H, 4, 4); log_w: (H,) eq. 6 in log space (−inf: invalid)."""

    obj: jax.Array
    T_world_obj: jax.Array
    log_w: jax.Array


def cloud_features(points: jax.Array, mask: jax.Array, params: RansacParams = RansacParams()) -> CloudFeatures:
    """Normals, FPFH and the interior flag of a tactile cloud (M, 3) with mask (M,)."""
    k = params.k_neighbors
    n_idx, n_ok = radius_neighbors(points, mask, params.normal_radius, k)
    normals, _ = estimate_normals(points, n_idx, n_ok)
    w = mask.astype(points.dtype)
    centroid = jnp.sum(points * w[:, None], 0) / jnp.maximum(jnp.sum(w), 1.0)
    normals = orient_normals(normals, points - centroid)
    f_idx, f_ok = radius_neighbors(points, mask, params.feature_radius, k)
    feats = fpfh(points, normals, f_idx, f_ok)
    cnt = jnp.sum(f_ok, 1)
    mean = jnp.sum(points[f_idx] * f_ok[..., None], 1) / jnp.maximum(cnt, 1)[:, None]
    off = jnp.linalg.norm(mean - points, axis=-1)
    interior = mask & (cnt >= params.min_neighbors) & (off < params.boundary_offset * params.feature_radius)
    return CloudFeatures(normals, jnp.where(mask[:, None], feats, 0.0), interior)


def sample_triplet(key: jax.Array, points: jax.Array, ok: jax.Array, min_spacing: jax.Array):
    """Indices (3,) of three ``ok`` points pairwise ≥ ``min_spacing`` apart, and whether found."""
    k1, k2, k3 = jax.random.split(key, 3)
    pick = lambda k, m: jax.random.categorical(k, jnp.where(m, 0.0, -jnp.inf))
    i1 = pick(k1, ok)
    ok2 = ok & (jnp.linalg.norm(points - points[i1], axis=-1) >= min_spacing)
    i2 = pick(k2, ok2)
    ok3 = ok2 & (jnp.linalg.norm(points - points[i2], axis=-1) >= min_spacing)
    i3 = pick(k3, ok3)
    return jnp.stack([i1, i2, i3]), ok.any() & ok2.any() & ok3.any()


def prune(feat_matrix: jax.Array, f: jax.Array, w: int) -> jax.Array:
    """Rows (W,) of the W nearest features to f (33,) in the index (F, 33) (exact, Euclidean)."""
    d2 = jnp.sum(feat_matrix * feat_matrix, 1) - 2.0 * feat_matrix @ f
    return jax.lax.top_k(-d2, w)[1]


def register_triplet(key: jax.Array, db, rows: jax.Array, p_world: jax.Array, n: int, dist_tol: float):
    """R = ``n`` registrations of one cloud triplet p_world (3, 3) against pruned rows (3, W).

    Returns obj (n,), T_world_obj (n, 4, 4) and validity (n,).
    """
    obj = db.feat_obj[rows]                                              # (3, W)
    q = db.coarse_points[obj, db.feat_point[rows]]                       # (3, W, 3) object frame
    d12 = jnp.linalg.norm(p_world[0] - p_world[1])
    d13 = jnp.linalg.norm(p_world[0] - p_world[2])
    d23 = jnp.linalg.norm(p_world[1] - p_world[2])
    W = rows.shape[1]

    def one(k):
        ka, kb, kc = jax.random.split(k, 3)
        a = jax.random.randint(ka, (), 0, W)
        o, qa = obj[0, a], q[0, a]
        ok_b = (obj[1] == o) & (jnp.abs(jnp.linalg.norm(q[1] - qa, axis=-1) - d12) < dist_tol)
        b = jax.random.categorical(kb, jnp.where(ok_b, 0.0, -jnp.inf))
        qb = q[1, b]
        ok_c = ((obj[2] == o) & (jnp.abs(jnp.linalg.norm(q[2] - qa, axis=-1) - d13) < dist_tol)
                & (jnp.abs(jnp.linalg.norm(q[2] - qb, axis=-1) - d23) < dist_tol))
        c = jax.random.categorical(kc, jnp.where(ok_c, 0.0, -jnp.inf))
        T = kabsch(jnp.stack([qa, qb, q[2, c]]), p_world)
        return o, T, ok_b.any() & ok_c.any()

    return jax.vmap(one)(jax.random.split(key, n))


def random_valid_subset(key: jax.Array, points: jax.Array, mask: jax.Array, n: int):
    """Up to ``n`` (static) random valid points of a masked cloud: (min(n, M), 3) and their mask
    (valid points first, so padding is only used when fewer than n are valid)."""
    n = min(n, points.shape[0])
    order = jnp.argsort(jnp.where(mask, jax.random.uniform(key, mask.shape), 2.0))[:n]
    return points[order], mask[order]


def batch_ransac(key: jax.Array, db, points: jax.Array, mask: jax.Array,
                 params: RansacParams = RansacParams()) -> Hypotheses:
    """All N·R weighted hypotheses of Batch RANSAC for one cloud (M, 3) world with mask (M,).

    Args:
      key: PRNG key (split into triplet, registration and evaluation sub-keys).
      db: the :class:`~tactile_jax.ObjectDatabase`.
    """
    k_tri, k_reg, k_eval = jax.random.split(key, 3)
    feats = cloud_features(points, mask, params)
    big = 1e6
    lo = jnp.min(jnp.where(mask[:, None], points, big), 0)
    hi = jnp.max(jnp.where(mask[:, None], points, -big), 0)
    extent = jnp.max(jnp.where(mask.any(), hi - lo, 0.0))
    spacing = jnp.minimum(params.min_spacing, 0.3 * extent)
    N, R, W = params.n_triplets, params.n_registrations, min(params.w_prune, db.feat_matrix.shape[0])

    idx, tri_ok = jax.vmap(lambda k: sample_triplet(k, points, feats.interior, spacing))(
        jax.random.split(k_tri, N))                                      # (N, 3), (N,)
    rows = jax.vmap(jax.vmap(lambda f: prune(db.feat_matrix, f, W)))(feats.features[idx])   # (N, 3, W)
    # triplets in chunks: one triplet's R registrations hold R × W candidate masks
    obj, T, ok = jax.lax.map(lambda a: register_triplet(a[0], db, a[1], points[a[2]], R, params.dist_tol),
                             (jax.random.split(k_reg, N), rows, idx), batch_size=params.triplet_batch)
    ok = ok & tri_ok[:, None]
    obj, T, ok = obj.reshape(-1), T.reshape(-1, 4, 4), ok.reshape(-1)
    # an invalid sample (no triplet, no consistent partner) may hold a degenerate pose: mask it
    ok = ok & jnp.all(jnp.isfinite(T), axis=(1, 2))
    T = jnp.where(ok[:, None, None], T, jnp.eye(4, dtype=T.dtype))

    # evaluate on a random subset of the valid points (fixed size)
    pe, me = random_valid_subset(k_eval, points, mask, params.eval_points)
    score = jax.vmap(lambda o, T_: log_contact_likelihood(db.field, o, T_, pe, me, params.d_outlier))
    log_w = jnp.where(ok, score(obj, T), -jnp.inf)
    if params.refine_top > 0:
        # triplet poses come from 4.5 mm coarse points: polish the best few with ICP, re-score
        _, top = jax.lax.top_k(log_w, params.refine_top)
        T_ref, _ = jax.vmap(lambda o, T_: icp(db.field, db.fine_points, o, T_, pe, me, db.fine_normals,
                                              max_iter=params.refine_iter))(obj[top], T[top])
        w_ref = jnp.where(jnp.isfinite(log_w[top]), score(obj[top], T_ref), -jnp.inf)
        good = jnp.isfinite(w_ref) & jnp.all(jnp.isfinite(T_ref), axis=(1, 2))
        T = T.at[top].set(jnp.where(good[:, None, None], T_ref, T[top]))
        log_w = log_w.at[top].set(jnp.where(good, w_ref, log_w[top]))
    return Hypotheses(obj.astype(jnp.int32), T, log_w)


def best(h: Hypotheses):
    """The maximum-weight hypothesis: (obj (), T_world_obj (4, 4), log_w ()); obj = −1 with the
    identity pose and log_w = −inf when no hypothesis is valid (too few interior points yet)."""
    i = jnp.argmax(h.log_w)
    ok = jnp.isfinite(h.log_w[i])
    return (jnp.where(ok, h.obj[i], -1), jnp.where(ok, h.T_world_obj[i], jnp.eye(4, dtype=h.T_world_obj.dtype)),
            h.log_w[i])
