"""A NumPy/SciPy reference of one estimator step: the oracle of the tests, the benchmarks' baseline.

Written apart from the JAX code, as a NumPy user would write it: float64, cKDTree nearest
neighbours on the database fine clouds, ``np.linalg.svd`` for Kabsch and a Python loop over
particles and triplets. It implements the same equations with the same parameters:

* :func:`log_likelihood_np` — eq. 5-10. ``distance="kdtree"`` uses exact nearest-neighbour
  distances (the paper's k-d trees); ``distance="field"`` re-implements the distance-field lookup
  of :func:`~tactile_jax.field_distance` in NumPy (trilinear inside the near grid, the same lower
  bounds outside), so that the JAX likelihoods can be checked to float32 round-off.
* :func:`icp_np` — point-to-plane ICP with cKDTree correspondences and the pose-change limit.
* :func:`batch_ransac_np` — §4.3.2 with the same steps as :func:`~tactile_jax.batch_ransac`,
  except that every hypothesis is scored on all evaluation points (no two-stage screening) and
  the cloud is not reduced before its features.
* :func:`bricppf_step_np` — Algorithm 1, one step.

Random draws use a ``numpy.random.Generator``; results are statistically, not bitwise, equal to
the JAX ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from ..geometry.reference import fpfh_reference, normals_reference


# ----------------------------------------------------------------------------- database tables

@dataclass
class ReferenceDB:
    """NumPy copies of what the estimators read from an :class:`~tactile_jax.ObjectDatabase`."""

    fine: list                      # per object (Nf_o, 3) fine cloud, object frame
    fine_normals: list              # per object (Nf_o, 3)
    coarse: np.ndarray              # (O, Nc, 3)
    feat_matrix: np.ndarray         # (F, 33)
    feat_obj: np.ndarray            # (F,)
    feat_point: np.ndarray          # (F,)
    field: dict                     # the stacked DistanceField as NumPy arrays

    @classmethod
    def from_database(cls, db) -> "ReferenceDB":
        fm = np.asarray(db.fine_mask)
        fp, fn = np.asarray(db.fine_points, np.float64), np.asarray(db.fine_normals, np.float64)
        return cls([fp[o][fm[o]] for o in range(len(fm))], [fn[o][fm[o]] for o in range(len(fm))],
                   np.asarray(db.coarse_points, np.float64), np.asarray(db.feat_matrix, np.float64),
                   np.asarray(db.feat_obj), np.asarray(db.feat_point),
                   {k: np.asarray(v, np.float64) for k, v in db.field._asdict().items()
                    if k != "closest"})

    @cached_property
    def trees(self) -> list:
        return [cKDTree(f) for f in self.fine]


# ----------------------------------------------------------------------------- distances

def _trilinear(grid: np.ndarray, u: np.ndarray, cell: float | None):
    """Values (P,) at node coordinates u (P, 3) and, with ``cell``, the Lipschitz lower bound."""
    g = grid.shape[0]
    i0 = np.clip(np.floor(u), 0, g - 2).astype(int)
    f = u - i0
    val = np.zeros(len(u))
    lower = np.full(len(u), -np.inf)
    for corner in np.ndindex(2, 2, 2):
        c = np.array(corner)
        w = np.prod(np.where(c == 1, f, 1.0 - f), axis=1)
        node = grid[i0[:, 0] + c[0], i0[:, 1] + c[1], i0[:, 2] + c[2]]
        val += w * node
        if cell is not None:
            lower = np.maximum(lower, node - np.linalg.norm((f - c) * cell, axis=1))
    return val, np.maximum(lower, 0.0)


def _outside_bound(delta: np.ndarray, margin: np.ndarray, lower_q: np.ndarray):
    m = np.where(delta < 0, margin[0], margin[1])
    d2 = np.sum(delta ** 2, 1)
    return np.sqrt(d2 + 2.0 * np.sum(m * np.abs(delta), 1) + lower_q ** 2), d2 > 0


def field_distance_np(field: dict, obj: int, p_obj: np.ndarray) -> np.ndarray:
    """The distance-field lookup of :func:`~tactile_jax.field_distance` for points (P, 3)."""
    def project(origin, cell, g):
        u = (p_obj - origin) / cell
        uq = np.clip(u, 0.0, g - 1.0)
        return uq, (u - uq) * cell

    cell, far_cell = float(field["cell"][obj]), float(field["far_cell"][obj])
    uq, delta = project(field["origin"][obj], cell, field["dist"].shape[-1])
    d_near, lower_q = _trilinear(field["dist"][obj], uq, cell)
    fq, fdelta = project(field["far_origin"][obj], far_cell, field["far_dist"].shape[-1])
    _, lower_far = _trilinear(field["far_dist"][obj], fq, far_cell)
    d_beyond, beyond = _outside_bound(fdelta, field["far_margin"][obj], lower_far)
    d_bound, outside = _outside_bound(delta, field["margin"][obj], lower_q)
    return np.where(outside, np.where(beyond, d_beyond, np.maximum(lower_far, d_bound)), d_near)


def _to_obj(T_world_obj: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
    return (p_world - t) @ R


def distances_np(ref: ReferenceDB, obj: int, T_world_obj: np.ndarray, p_world: np.ndarray,
                 distance: str = "kdtree") -> np.ndarray:
    p = _to_obj(np.asarray(T_world_obj, np.float64), np.asarray(p_world, np.float64))
    if distance == "kdtree":
        return ref.trees[obj].query(p)[0]
    if distance == "field":
        return field_distance_np(ref.field, obj, p)
    raise ValueError(f"distance: {distance!r} is not 'kdtree' or 'field'")


# ----------------------------------------------------------------------------- eq. 5-10

def log_likelihood_np(ref: ReferenceDB, obj: int, T_world_obj: np.ndarray, contacts: np.ndarray,
                      contact_mask: np.ndarray, free: np.ndarray | None = None,
                      free_mask: np.ndarray | None = None, d_outlier: float = 0.2,
                      d_thresh: float = 0.02, lam: float = 0.02, distance: str = "kdtree"):
    """(log p_cont (eq. 6/8), log p_free (eq. 10)) of one hypothesis; their sum is eq. 7."""
    c = np.asarray(contacts)[np.asarray(contact_mask, bool)]
    if len(c):
        d = distances_np(ref, obj, T_world_obj, c, distance)
        log_c = -np.mean(np.where(d < d_outlier, (d / d_outlier) ** 2, 1.0))
    else:
        log_c = 0.0
    log_f = 0.0
    if free is not None:
        q = np.asarray(free)[np.asarray(free_mask, bool)]
        if len(q):
            d = distances_np(ref, obj, T_world_obj, q, distance)
            log_f = -lam * np.sum(np.where(d <= d_thresh, (d_thresh ** 2 - d ** 2) / d_thresh ** 2, 0.0))
    return float(log_c), float(log_f)


# ----------------------------------------------------------------------------- SE(3)

def kabsch_np(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Weighted Kabsch by SVD: T (4, 4) with R src + t ≈ dst."""
    w = np.ones(len(src)) if w is None else np.asarray(w, np.float64)
    if w.sum() <= 0:
        return np.eye(4)
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    H = ((src - cs) * w[:, None]).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cd - R @ cs
    return T


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def clamp_change_np(T_new, T_ref, max_translation, max_rotation):
    D = np.linalg.inv(T_ref) @ T_new
    w = Rotation.from_matrix(D[:3, :3]).as_rotvec()
    th = np.linalg.norm(w)
    if th > max_rotation:
        w = w * max_rotation / th
    t = D[:3, 3]
    n = np.linalg.norm(t)
    if n > max_translation:
        t = t * max_translation / n
    return T_ref @ _pose(Rotation.from_rotvec(w).as_matrix(), t)


# ----------------------------------------------------------------------------- ICP

def icp_np(ref: ReferenceDB, obj: int, T_world_obj: np.ndarray, points: np.ndarray, mask: np.ndarray,
           max_iter: int = 30, d_max: float = 0.03, tol: float = 1e-5, max_translation: float = 0.03,
           max_rotation: float = 0.2618):
    """Point-to-plane ICP of one hypothesis (cKDTree correspondences); returns (T, iterations)."""
    T0 = np.asarray(T_world_obj, np.float64)
    T = T0.copy()
    pw = np.asarray(points, np.float64)[np.asarray(mask, bool)]
    fine, normals, tree = ref.fine[obj], ref.fine_normals[obj], ref.trees[obj]
    it = 0
    while it < max_iter:
        p = _to_obj(T, pw)
        d, j = tree.query(p)
        keep = d < d_max
        it += 1
        if keep.sum() == 0:
            break
        p, q, n = p[keep], fine[j[keep]], normals[j[keep]]
        A = np.concatenate([np.cross(p, n), n], 1)
        b = np.sum((q - p) * n, 1)
        x = np.linalg.solve(A.T @ A + 1e-9 * np.eye(6), A.T @ b)
        D = _pose(Rotation.from_rotvec(x[:3]).as_matrix(), x[3:])
        T_new = clamp_change_np(T @ np.linalg.inv(D), T0, max_translation, max_rotation)
        step = np.linalg.inv(T) @ T_new
        T = T_new
        if np.linalg.norm(step[:3, 3]) < tol and np.linalg.norm(Rotation.from_matrix(step[:3, :3]).as_rotvec()) < tol:
            break
    return T, it


# ----------------------------------------------------------------------------- Batch RANSAC

def cloud_features_np(points: np.ndarray, params):
    """Oriented PCA normals, FPFH and the interior flag of a (compact, valid) cloud (M, 3)."""
    pts = np.asarray(points, np.float64)
    tree = cKDTree(pts)
    normals = normals_reference(pts, params.normal_radius)
    away = np.sum(normals * (pts - pts.mean(0)), 1) < 0
    normals[away] *= -1
    feats = fpfh_reference(pts, normals, params.feature_radius) if len(pts) else np.zeros((0, 33))
    interior = np.zeros(len(pts), bool)
    for i, p in enumerate(pts):
        nb = [j for j in tree.query_ball_point(p, params.feature_radius) if j != i]
        if len(nb) >= params.min_neighbors:
            interior[i] = np.linalg.norm(pts[nb].mean(0) - p) < params.boundary_offset * params.feature_radius
    return normals, feats, interior


def batch_ransac_np(rng: np.random.Generator, ref: ReferenceDB, points: np.ndarray, mask: np.ndarray,
                    params, distance: str = "kdtree", features=None):
    """All N·R hypotheses of §4.3.2: (obj (H,), T_world_obj (H, 4, 4), log_w (H,); −inf invalid).

    ``features``: :func:`cloud_features_np` of the masked cloud, to reuse over several draws on
    one cloud (they depend on the cloud alone; computing them is most of a call's time)."""
    pts = np.asarray(points, np.float64)[np.asarray(mask, bool)]
    N, R = params.n_triplets, params.n_registrations
    W = min(params.w_prune, len(ref.feat_matrix))
    objs, Ts, log_w = np.zeros(N * R, int), np.tile(np.eye(4), (N * R, 1, 1)), np.full(N * R, -np.inf)
    if len(pts) < 3:
        return objs, Ts, log_w
    _, feats, interior = cloud_features_np(pts, params) if features is None else features
    spacing = max(min(params.min_spacing, 0.3 * float(np.max(pts.max(0) - pts.min(0)))),
                  0.25 * params.min_spacing)
    fm2 = np.sum(ref.feat_matrix ** 2, 1)
    ev = pts[rng.permutation(len(pts))[:params.eval_points]]
    h = 0
    for _ in range(N):
        ok = interior.copy()
        tri = []
        for _k in range(3):
            if not ok.any():
                break
            i = rng.choice(np.flatnonzero(ok))
            tri.append(i)
            ok &= np.linalg.norm(pts - pts[i], axis=1) >= spacing
            if len(tri) == 2:                            # the third point: not collinear
                u = (pts[tri[1]] - pts[tri[0]]) / max(np.linalg.norm(pts[tri[1]] - pts[tri[0]]), 1e-12)
                r = pts - pts[tri[0]]
                ok &= np.linalg.norm(r - (r @ u)[:, None] * u, axis=1) >= 0.25 * spacing
        if len(tri) < 3:
            h += R
            continue
        rows = [np.argpartition(fm2 - 2.0 * ref.feat_matrix @ feats[i], W - 1)[:W] for i in tri]
        o = [ref.feat_obj[r] for r in rows]
        q = [ref.coarse[o[k], ref.feat_point[rows[k]]] for k in range(3)]
        p = pts[tri]
        d12, d13, d23 = (np.linalg.norm(p[0] - p[1]), np.linalg.norm(p[0] - p[2]),
                         np.linalg.norm(p[1] - p[2]))
        for _r in range(R):
            a = rng.integers(W)
            ok_b = (o[1] == o[0][a]) & (np.abs(np.linalg.norm(q[1] - q[0][a], axis=1) - d12) < params.dist_tol)
            if ok_b.any():
                b = rng.choice(np.flatnonzero(ok_b))
                ok_c = ((o[2] == o[0][a]) & (np.abs(np.linalg.norm(q[2] - q[0][a], axis=1) - d13) < params.dist_tol)
                        & (np.abs(np.linalg.norm(q[2] - q[1][b], axis=1) - d23) < params.dist_tol))
                if ok_c.any():
                    c = rng.choice(np.flatnonzero(ok_c))
                    objs[h] = o[0][a]
                    Ts[h] = kabsch_np(np.stack([q[0][a], q[1][b], q[2][c]]), p)
                    log_w[h] = log_likelihood_np(ref, objs[h], Ts[h], ev, np.ones(len(ev), bool),
                                                 d_outlier=params.d_outlier, distance=distance)[0]
            h += 1
    if params.refine_top > 0:
        top = np.argsort(-log_w)[:params.refine_top]
        for i in top[np.isfinite(log_w[top])]:
            T_ref, _ = icp_np(ref, objs[i], Ts[i], ev, np.ones(len(ev), bool), max_iter=params.refine_iter)
            Ts[i] = T_ref
            log_w[i] = log_likelihood_np(ref, objs[i], T_ref, ev, np.ones(len(ev), bool),
                                         d_outlier=params.d_outlier, distance=distance)[0]
    return objs, Ts, log_w


# ----------------------------------------------------------------------------- BRICPPF

def temper_np(log_w: np.ndarray, n_draws: int, ess_frac: float) -> np.ndarray:
    """β · log_w with the smallest β ≥ 1 at which ESS(w^β) ≤ ess_frac · n_draws (SciPy root
    finding on log β); the oracle of :func:`tactile_jax.estimation.bricppf.temper`."""
    from scipy.optimize import brentq
    log_w = np.asarray(log_w, np.float64)
    ok = np.isfinite(log_w)
    if ess_frac <= 0 or not ok.any():
        return log_w
    x = log_w[ok] - log_w[ok].max()
    target = ess_frac * n_draws

    def ess(lb):
        a = np.exp(lb) * x
        w = np.exp(a - np.logaddexp.reduce(a))
        return 1.0 / np.sum(w * w)

    out = np.full_like(log_w, -np.inf)
    if ess(0.0) <= target or ess(np.log(1e12)) > target:
        out[ok] = x if ess(0.0) <= target else 1e12 * x
        return out
    out[ok] = np.exp(brentq(lambda lb: ess(lb) - target, 0.0, np.log(1e12), xtol=1e-10)) * x
    return out


def bricppf_step_np(rng: np.random.Generator, obj: np.ndarray, T_world_obj: np.ndarray,
                    score: np.ndarray, contacts, contact_mask, free, free_mask, ref: ReferenceDB,
                    params, distance: str = "kdtree"):
    """One step of Algorithm 1 for particles (obj (n,), T_world_obj (n, 4, 4), score (n,));
    returns the new (obj, T_world_obj, score) and the recognised (obj, T_world_obj)."""
    n, n_keep = params.n_particles, params.n_keep
    c = np.asarray(contacts, np.float64)[np.asarray(contact_mask, bool)]
    c = c[rng.permutation(len(c))[:params.eval_contacts]]
    cm = np.ones(len(c), bool)
    lik = lambda o, T: sum(log_likelihood_np(ref, o, T, c, cm, free, free_mask, params.d_outlier,
                                             params.d_thresh, params.lam, distance))
    T_new, s_new = np.array(T_world_obj, np.float64), np.full(n, -np.inf)
    for i in range(n):                                   # lines 3-7
        if not np.isfinite(score[i]):
            continue
        delta = _pose(Rotation.from_rotvec(params.sigma_rot * rng.normal(size=3)).as_matrix(),
                      params.sigma_pos * rng.normal(size=3))
        T_new[i], _ = icp_np(ref, obj[i], T_world_obj[i] @ delta, c, cm, params.icp_iter,
                             max_translation=params.icp_max_translation,
                             max_rotation=params.icp_max_rotation)
        s_new[i] = lik(obj[i], T_new[i])
    ok = np.isfinite(s_new)
    keep = np.flatnonzero(~ok)[:max(n_keep - ok.sum(), 0)]     # too few alive: dead ones fill up
    if ok.any():                                         # lines 8-10: without replacement ∝ w
        # without replacement ∝ w, in log space (Gumbel keys: tempered weights may underflow)
        lw = temper_np(s_new[ok], n_keep, params.ess_frac) + rng.gumbel(size=ok.sum())
        keep = np.concatenate([np.flatnonzero(ok)[np.argsort(-lw, kind="stable")[:min(n_keep, ok.sum())]], keep])
    o_k, T_k, s_k = list(obj[keep]), list(T_new[keep]), list(s_new[keep])
    n_new = n - n_keep
    # lines 11-14; kept particles that are dead are refilled with the best hypotheses
    ho, hT, hw = batch_ransac_np(rng, ref, contacts, contact_mask, params.ransac, distance)
    valid = np.isfinite(hw)
    best_first = [j for j in np.argsort(-hw, kind="stable") if valid[j]]
    for i in range(len(s_k)):
        if not np.isfinite(s_k[i]) and best_first:
            j = best_first.pop(0)
            o_k[i], T_k[i], s_k[i] = ho[j], hT[j], lik(ho[j], hT[j])
    hw_t = temper_np(hw, n_new, params.ess_frac)
    for _ in range(n_new):
        if valid.any():
            p = np.exp(hw_t[valid])
            j = rng.choice(np.flatnonzero(valid), p=p / p.sum())
            o_k.append(ho[j]), T_k.append(hT[j]), s_k.append(lik(ho[j], hT[j]))
        else:
            o_k.append(0), T_k.append(np.eye(4)), s_k.append(-np.inf)
    o_k, T_k, s_k = np.array(o_k), np.array(T_k), np.array(s_k)
    b = int(np.argmax(s_k))
    best = (int(o_k[b]), T_k[b]) if np.isfinite(s_k[b]) else (-1, np.eye(4))
    return (o_k, T_k, s_k), best
