"""Cumulative edges split at corners (tactile_jax.sensing.edge_segments) against a NumPy/SciPy oracle."""

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

import jax
import jax.numpy as jnp

from tactile_jax.sensing.edge_segments import EdgeSplitParams, local_directions, split_at_corners

C = 1024
P = EdgeSplitParams()


def _cube_edges(rng, side=0.08, spacing=0.0015, noise=0.0005, origin=(0.0, 0.0, 0.0)):
    t = np.arange(0.0, side, spacing)
    out = []
    for a in range(3):
        for b in (0.0, side):
            for c in (0.0, side):
                e = np.zeros((len(t), 3))
                e[:, a], e[:, (a + 1) % 3], e[:, (a + 2) % 3] = t, b, c
                out.append(e)
    return np.concatenate(out) + np.asarray(origin) + rng.normal(0, noise, (12 * len(t), 3))


def _circle(rng, radius=0.03, spacing=0.0015, noise=0.0005, centre=(0.0, 0.0, 0.0)):
    th = np.arange(0.0, 2 * np.pi, spacing / radius)
    p = np.stack([radius * np.cos(th), radius * np.sin(th), 0 * th], 1) + np.asarray(centre)
    return p + rng.normal(0, noise, p.shape)


def _pack(rng, clouds):
    """Shuffled into C slots: points (C, 3) float32 and labels (C,) int32 (-1: empty)."""
    pts = np.concatenate(clouds)
    lab = np.concatenate([np.full(len(c), k) for k, c in enumerate(clouds)])
    perm = rng.permutation(len(pts))
    P_, L_ = np.zeros((C, 3), np.float32), np.full(C, -1, np.int32)
    P_[: len(pts)], L_[: len(pts)] = pts[perm], lab[perm]
    return P_, L_


def _oracle(points, label, p: EdgeSplitParams):
    """Independent NumPy/SciPy version: per-point eigh of the neighbourhood covariance, links,
    scipy connected components, a segment's id = its smallest index."""
    points = points.astype(np.float64)
    ok = label >= 0
    n = len(points)
    d2 = ((points[:, None] - points[None]) ** 2).sum(-1)
    same = (label[:, None] == label[None]) & ok[:, None] & ok[None]
    v, lin = np.zeros((n, 3)), np.zeros(n)
    for i in np.nonzero(ok)[0]:
        q = points[same[i] & (d2[i] < p.radius ** 2)]
        if len(q) < 3:
            continue
        w, vec = np.linalg.eigh(np.cov(q.T, bias=True))
        v[i], lin[i] = vec[:, -1], w[-1] / max(w.sum(), 1e-300)
    linear = ok & (lin >= p.min_linearity)
    lines = linear[:, None] & linear[None] & (np.abs(v @ v.T) >= math.cos(p.max_angle))
    blobs = ~linear[:, None] & ~linear[None]
    adj = same & (d2 < p.link ** 2) & (lines | blobs)
    _, comp = connected_components(csr_matrix(adj), directed=False)
    out = np.full(n, -1)
    for c in np.unique(comp[ok]):
        members = np.nonzero(ok & (comp == c))[0]
        need = p.min_points if linear[members[0]] else p.min_blob_points
        if len(members) >= need:
            out[members] = members.min()
    return out, lin


def test_cube_splits_into_its_twelve_edges_and_a_circle_stays_whole():
    rng = np.random.default_rng(0)
    cube = _cube_edges(rng)
    ring = _circle(rng, centre=(0.3, 0.0, 0.0))
    pts, lab = _pack(rng, [cube, ring])
    seg = np.asarray(jax.jit(split_at_corners)(jnp.asarray(pts), jnp.asarray(lab)))
    cube_seg = seg[lab == 0]
    ids, counts = np.unique(cube_seg[cube_seg >= 0], return_counts=True)
    assert len(ids) == 12, counts
    # each segment lies along one edge: its points vary along one axis only
    for s in ids:
        q = pts[seg == s]
        spread = np.sort(q.max(0) - q.min(0))
        assert spread[-1] > 0.05 and spread[1] < 0.005, spread
    # the few points around each corner are dropped, nothing else: at most ~1 cm per corner
    assert (cube_seg < 0).sum() < 8 * 3 * 8
    ring_seg = seg[lab == 1]
    assert len(np.unique(ring_seg[ring_seg >= 0])) == 1 and (ring_seg >= 0).all()
    # labels never mix: a segment belongs to one label
    for s in np.unique(seg[seg >= 0]):
        assert len(np.unique(lab[seg == s])) == 1


@pytest.mark.parametrize("seed", [1, 2])
def test_split_matches_the_scipy_oracle(seed):
    rng = np.random.default_rng(seed)
    clouds = [_cube_edges(rng, side=0.06, noise=0.0007), _circle(rng, radius=0.025, centre=(0.2, 0.1, 0.0)),
              _cube_edges(rng, side=0.04, spacing=0.002, origin=(-0.2, 0.0, 0.05))]
    pts, lab = _pack(rng, clouds)
    seg = np.asarray(jax.jit(split_at_corners)(jnp.asarray(pts), jnp.asarray(lab)))
    want, lin_np = _oracle(pts, lab, P)
    _, lin = local_directions(jnp.asarray(pts), jnp.asarray(lab), P.radius)
    # power iteration converges slowly only where λ₁ ≈ λ₂, far below the threshold
    np.testing.assert_allclose(np.asarray(lin), lin_np, atol=5e-3)
    np.testing.assert_allclose(np.asarray(lin)[lin_np > 0.7], lin_np[lin_np > 0.7], atol=1e-3)
    # points whose linearity sits within float32 noise of the threshold may go either way
    clear = np.abs(lin_np - P.min_linearity) > 2e-3
    assert (seg[clear] == want[clear]).mean() > 0.99
    # as partitions of the clearly decided points: the same groups
    pairs = lambda s: {(a, b) for a, b in zip(s[clear], np.arange(C)[clear]) if a >= 0}
    got_groups = {}
    for a, i in pairs(seg):
        got_groups.setdefault(a, set()).add(i)
    want_groups = {}
    for a, i in pairs(want):
        want_groups.setdefault(a, set()).add(i)
    matched = sum(1 for g in want_groups.values() if any(len(g ^ h) <= 2 for h in got_groups.values()))
    assert matched >= len(want_groups) - 1, (len(want_groups), len(got_groups))


def test_a_band_of_edge_points_stays_one_blob():
    """Edge points smeared over a 1.5 cm band (no line anywhere) stay one segment, as edge
    following merged them; a short line beside them is cut off the band."""
    rng = np.random.default_rng(4)
    band = rng.uniform(0, 1, (300, 3)) * np.array([0.06, 0.015, 0.001])
    line = np.stack([np.arange(0.0, 0.04, 0.0015), np.zeros(27), np.zeros(27)], 1) + np.array([0.062, 0.0075, 0])
    pts, lab = _pack(rng, [np.concatenate([band, line])])
    seg = np.asarray(split_at_corners(jnp.asarray(pts), jnp.asarray(lab)))
    n = len(band)
    want, _ = _oracle(pts, lab, P)
    np.testing.assert_array_equal(seg, want)
    ids, counts = np.unique(seg[seg >= 0], return_counts=True)
    assert len(ids) == 2 and counts.max() > 0.9 * n, counts


def test_vmap_equals_single_calls_and_disabled_split_keeps_labels():
    rng = np.random.default_rng(3)
    a = _pack(rng, [_cube_edges(rng), _circle(rng, centre=(0.3, 0, 0))])
    b = _pack(rng, [_circle(rng, radius=0.04)])
    empty = (np.zeros((C, 3), np.float32), np.full(C, -1, np.int32))
    pts = jnp.asarray(np.stack([a[0], b[0], empty[0]]))
    lab = jnp.asarray(np.stack([a[1], b[1], empty[1]]))
    batched = np.asarray(jax.jit(jax.vmap(split_at_corners))(pts, lab))
    for i in range(3):
        np.testing.assert_array_equal(batched[i], np.asarray(split_at_corners(pts[i], lab[i])))
    assert (batched[2] == -1).all()
    off = EdgeSplitParams(enabled=False, min_points=1)
    seg = np.asarray(jax.jit(lambda p, l: split_at_corners(p, l, off))(pts[0], lab[0]))
    la = np.asarray(lab[0])
    for k in (0, 1):
        assert (seg[la == k] == np.nonzero(la == k)[0].min()).all()
    assert (seg[la < 0] == -1).all()
