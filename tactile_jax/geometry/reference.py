"""Independent NumPy/SciPy references for the JAX geometry kernels (test oracles, baselines).

Written separately from the JAX code on purpose: explicit loops (over points, or over pairs),
cKDTree ball queries with no neighbourhood cap, float64 throughout.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree


def fpfh_reference(points: np.ndarray, normals: np.ndarray, radius: float) -> np.ndarray:
    """FPFH (33 bins) of every point using all neighbours within ``radius``.

    Follows the definition in :mod:`tactile_jax.geometry.fpfh`: a loop over points, each point's
    pairs with all of its neighbours at once (the same values as a loop over single pairs, bit
    for bit on the database's clouds, five times faster).
    """
    pts = np.asarray(points, np.float64)
    nrm = np.asarray(normals, np.float64)
    tree = cKDTree(pts)
    nbrs = [np.array([j for j in tree.query_ball_point(p, radius) if j != i], np.int64)
            for i, p in enumerate(pts)]

    def blocks100(h):
        h = h.reshape(3, 11)
        s = h.sum(1, keepdims=True)
        return np.where(s > 1e-12, h * 100.0 / np.where(s > 1e-12, s, 1.0), 0.0).ravel()

    def bins(x, lo, hi):
        return np.clip(np.floor((x - lo) / (hi - lo) * 11).astype(np.int64), 0, 10)

    spfh = np.zeros((len(pts), 33))
    for i in range(len(pts)):
        j = nbrs[i]
        d = pts[j] - pts[i]
        dist = np.sqrt(np.sum(d * d, 1))
        far = dist > 1e-9
        j, d = j[far], d[far] / dist[far, None]
        ns, nt = np.tile(nrm[i], (len(j), 1)), nrm[j].copy()
        # the source is the point whose normal is closer to d
        swap = np.abs(d @ nrm[i]) < np.abs(np.sum(nt * d, 1))
        ns[swap], nt[swap], d[swap] = nt[swap], nrm[i], -d[swap]
        v = np.cross(d, ns)
        vn = np.sqrt(np.sum(v * v, 1))
        ok = vn > 1e-9
        v, ns, nt, d = v[ok] / vn[ok, None], ns[ok], nt[ok], d[ok]
        w = np.cross(ns, v)
        theta = np.arctan2(np.sum(w * nt, 1), np.sum(ns * nt, 1))
        h = np.zeros(33)
        np.add.at(h, bins(theta, -math.pi, math.pi), 1)
        np.add.at(h, 11 + bins(np.sum(v * nt, 1), -1.0, 1.0), 1)
        np.add.at(h, 22 + bins(np.sum(ns * d, 1), -1.0, 1.0), 1)
        spfh[i] = blocks100(h)

    out = np.zeros_like(spfh)
    for i in range(len(pts)):
        j = nbrs[i]
        dist = np.linalg.norm(pts[j] - pts[i], axis=1)
        far = dist > 1e-9
        acc = (spfh[j[far]] / dist[far, None]).sum(0)
        acc = blocks100(acc / max(int(far.sum()), 1))
        out[i] = blocks100(spfh[i] + acc)
    return out


def normals_reference(points: np.ndarray, radius: float) -> np.ndarray:
    """PCA normals with all neighbours within ``radius`` (sign arbitrary)."""
    pts = np.asarray(points, np.float64)
    tree = cKDTree(pts)
    out = np.zeros_like(pts)
    for i, p in enumerate(pts):
        q = pts[tree.query_ball_point(p, radius)]
        c = np.cov((q - q.mean(0)).T, bias=True)
        out[i] = np.linalg.eigh(c)[1][:, 0]
    return out


def nearest_distance_reference(cloud: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance from each query to the closest cloud point (cKDTree)."""
    return cKDTree(np.asarray(cloud, np.float64)).query(np.asarray(queries, np.float64))[0]


def _pair_np(ps, ns, pt, nt):
    """(θ, α, φ) of one pair as :func:`tactile_jax.geometry.fpfh.pair_features`, or None."""
    d = pt - ps
    dist = math.sqrt(d @ d)
    if dist <= 1e-9:
        return None
    d = d / dist
    if abs(ns @ d) < abs(nt @ d):
        ps, ns, pt, nt, d = pt, nt, ps, ns, -d
    v = np.cross(d, ns)
    vn = math.sqrt(v @ v)
    if vn <= 1e-9:
        return None
    v /= vn
    w = np.cross(ns, v)
    return math.atan2(w @ nt, ns @ nt), v @ nt, ns @ d


def pfh_reference(points: np.ndarray, normals: np.ndarray, query: int, radius: float) -> np.ndarray:
    """PFH (125 bins) of one point: all pairs of {query} ∪ its neighbours within ``radius``."""
    pts = np.asarray(points, np.float64)
    nrm = np.asarray(normals, np.float64)
    nb = [query] + [j for j in cKDTree(pts).query_ball_point(pts[query], radius) if j != query]
    h = np.zeros(125)
    b5 = lambda x, lo, hi: min(max(int(math.floor((x - lo) / (hi - lo) * 5)), 0), 4)
    for a in range(len(nb)):
        for b in range(a + 1, len(nb)):
            f = _pair_np(pts[nb[a]], nrm[nb[a]], pts[nb[b]], nrm[nb[b]])
            if f is not None:
                h[b5(f[0], -math.pi, math.pi) + 5 * b5(f[1], -1, 1) + 25 * b5(f[2], -1, 1)] += 1
    return h * 100.0 / h.sum() if h.sum() > 0 else h


def spin_image_reference(points: np.ndarray, normals: np.ndarray, query: int, radius: float,
                         width: int = 8) -> np.ndarray:
    """Spin image ((width + 1)·(2·width + 1) bins, bilinear) of one point over its neighbours
    within ``radius`` (the point itself included, at a = β = 0)."""
    pts = np.asarray(points, np.float64)
    p, n = pts[query], np.asarray(normals, np.float64)[query]
    img = np.zeros((width + 1, 2 * width + 1))
    for j in cKDTree(pts).query_ball_point(p, radius):
        d = pts[j] - p
        beta = d @ n
        a = math.sqrt(max(d @ d - beta * beta, 0.0))
        if a > radius or abs(beta) > radius:
            continue
        u, v = a / radius * width, (beta / radius + 1) * width
        iu, iv = min(int(u), width - 1), min(int(v), 2 * width - 1)
        fu, fv = u - iu, v - iv
        img[iu, iv] += (1 - fu) * (1 - fv)
        img[iu + 1, iv] += fu * (1 - fv)
        img[iu, iv + 1] += (1 - fu) * fv
        img[iu + 1, iv + 1] += fu * fv
    return (img / img.sum() if img.sum() > 0 else img).ravel()
