"""The separating-axis box/triangle test of the exact link sweep, against an independent oracle:
clipping the triangle polygon by the box's six half-spaces (Sutherland-Hodgman, float64)."""

import jax
import jax.numpy as jnp
import numpy as np

from tactile_jax.geometry.raycast import triangles_from_mesh
from tactile_jax.sensing.contact import box_overlaps_triangles


def _clip_overlap(tri, half):
    """Oracle: the triangle overlaps the axis-aligned box [-half, half] iff clipping the triangle
    polygon by the six faces' half-spaces leaves a non-empty polygon (float64, exact up to eps)."""
    poly = [np.asarray(p, np.float64) for p in tri]
    for axis in range(3):
        for sign in (1.0, -1.0):
            out = []
            for i in range(len(poly)):
                a, b = poly[i], poly[(i + 1) % len(poly)]
                da, db = half[axis] - sign * a[axis], half[axis] - sign * b[axis]
                if da >= 0:
                    out.append(a)
                if (da >= 0) != (db >= 0):
                    out.append(a + (b - a) * (da / (da - db)))
            poly = out
            if not poly:
                return False
    return True


def test_box_triangle_overlap_matches_clipping_oracle(rng):
    n = 3000
    half = np.array([0.006, 0.017, 0.035])
    centre = rng.normal(size=3) * 0.01
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))
    # triangles around the box, many of them thin slivers, in the world frame
    c = centre + rng.uniform(-0.05, 0.05, size=(n, 1, 3))
    tri = c + rng.normal(size=(n, 3, 3)) * rng.choice([0.002, 0.01, 0.03], size=(n, 1, 1))
    tri[: n // 4, 2] = tri[: n // 4, 0] + 1e-3 * (tri[: n // 4, 1] - tri[: n // 4, 0]) + 1e-4
    faces = np.arange(3 * n).reshape(n, 3)
    tris = triangles_from_mesh(tri.reshape(-1, 3), faces, capacity=n + 8)
    got = np.asarray(jax.jit(box_overlaps_triangles)(tris, jnp.asarray(centre, jnp.float32),
                                                     jnp.asarray(R, jnp.float32), jnp.asarray(half, jnp.float32)))
    local = (tri - centre) @ R
    want = np.array([_clip_overlap(t, half) for t in local])
    assert not got[n:].any()                                   # padded slots never overlap
    # float32 may disagree only for triangles within a micrometre of touching the box
    gap = np.array([_clip_overlap(t, half + 1e-6) != _clip_overlap(t, half - 1e-6) for t in local])
    bad = (got[:n] != want) & ~gap
    assert want.mean() > 0.1 and (~want).mean() > 0.1          # both outcomes are exercised
    assert not bad.any(), np.flatnonzero(bad)[:10]
