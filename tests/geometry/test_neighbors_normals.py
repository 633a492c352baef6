import jax.numpy as jnp
import numpy as np
import trimesh

from tactile_jax.geometry import (estimate_normals, orient_normals, radius_neighbors,
                                  radius_neighbors_kdtree)
from tactile_jax.geometry.reference import normals_reference


def _sets(idx, valid):
    return [set(np.asarray(i)[np.asarray(v)].tolist()) for i, v in zip(idx, valid)]


def test_jax_neighbours_equal_kdtree(rng):
    pts = rng.uniform(0, 0.05, (700, 3)).astype(np.float32)
    mask = np.ones(700, bool)
    mask[-50:] = False                                      # padded tail
    i1, v1 = radius_neighbors(jnp.asarray(pts), jnp.asarray(mask), 0.008, k=64)
    i2, v2 = radius_neighbors_kdtree(pts[:650], 0.008, k=64)
    assert _sets(i1, v1)[:650] == _sets(i2, v2)
    assert not np.asarray(v1)[650:].any()
    # all neighbourhoods fit in k=64 here; with a small k the nearest are kept
    i3, v3 = radius_neighbors(jnp.asarray(pts), jnp.asarray(mask), 0.008, k=4)
    d = np.linalg.norm(pts[:650, None] - pts[None, :650], axis=-1)
    np.fill_diagonal(d, np.inf)
    for q in range(0, 650, 37):
        got = sorted(d[q, np.asarray(i3[q])[np.asarray(v3[q])]])
        want = sorted(d[q][d[q] <= 0.008])[:4]
        np.testing.assert_allclose(got, want, rtol=1e-5)


def test_grouped_neighbours_are_each_groups_own_kdtree_neighbours(rng):
    """With ``group`` a point's neighbours come from its own group only: the kd-tree neighbours
    of each group's points among that group alone; padded slots stay invalid."""
    pts = rng.uniform(0, 0.05, (600, 3)).astype(np.float32)
    group = rng.integers(0, 3, 600).astype(np.int32)
    mask = np.ones(600, bool)
    mask[-40:] = False
    i1, v1 = radius_neighbors(jnp.asarray(pts), jnp.asarray(mask), 0.008, k=64, group=jnp.asarray(group))
    got = _sets(i1, v1)
    for g in range(3):
        members = np.flatnonzero((group == g) & mask)
        i2, v2 = radius_neighbors_kdtree(pts[members], 0.008, k=64)
        want = [{int(members[j]) for j in s_} for s_ in _sets(i2, v2)]
        assert [got[m] for m in members] == want
    assert not np.asarray(v1)[~mask].any()


def test_normals_match_reference_and_orient(rng):
    sphere = trimesh.creation.icosphere(4, radius=0.05)
    pts = trimesh.sample.sample_surface_even(sphere, 3000, seed=0)[0]
    idx, valid = radius_neighbors_kdtree(pts, 0.01, 48)
    n, ok = estimate_normals(jnp.asarray(pts, jnp.float32), jnp.asarray(idx), jnp.asarray(valid))
    assert bool(ok.all())
    ref = normals_reference(pts, 0.01)
    cos = np.abs(np.sum(np.asarray(n) * ref, 1))
    assert cos.min() > 0.999
    out = orient_normals(n, jnp.asarray(pts, jnp.float32))  # outward on a sphere at the origin
    radial = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    assert np.sum(np.asarray(out) * radial, 1).min() > 0.99


def test_normals_degenerate_neighbourhoods_are_finite():
    pts = jnp.zeros((4, 3))
    idx = jnp.zeros((4, 5), jnp.int32)
    n, ok = estimate_normals(pts, idx, jnp.zeros((4, 5), bool))
    assert not bool(ok.any()) and bool(jnp.isfinite(n).all())
    line = jnp.stack([jnp.linspace(0, 1, 6), jnp.zeros(6), jnp.zeros(6)], 1)
    n, _ = estimate_normals(line, jnp.tile(jnp.arange(6, dtype=jnp.int32), (6, 1)), jnp.ones((6, 6), bool))
    assert bool(jnp.isfinite(n).all())
