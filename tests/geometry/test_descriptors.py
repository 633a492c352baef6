"""PFH and Spin Images (Appendix A) against the NumPy/cKDTree references."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tactile_jax.geometry import reference as ref
from tactile_jax.geometry.descriptors import PFH_DIM, SPIN_DIM, pfh, spin_image
from tactile_jax.geometry.neighbors import radius_neighbors


def _patch(rng, n=300):
    """A noisy saddle patch with exact normals, metres."""
    xy = rng.uniform(-0.02, 0.02, (n, 2))
    z = 8.0 * (xy[:, 0] ** 2 - 0.5 * xy[:, 1] ** 2)
    p = np.c_[xy, z]
    nrm = np.c_[-16.0 * xy[:, 0], 8.0 * xy[:, 1], np.ones(n)]
    return p.astype(np.float32), (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)


R = 0.012


def _query_neighbourhoods(p, queries, k=300):
    d2 = ((p[None] - p[queries][:, None]) ** 2).sum(-1)
    order = np.argsort(d2, axis=1)[:, :k]                      # the query itself first (d = 0)
    ok = np.take_along_axis(d2, order, 1) <= R * R
    return order.astype(np.int32), ok


def test_pfh_matches_reference_under_jit_and_vmap(rng):
    p, n = _patch(rng)
    q = np.array([0, 5, 17, 42])
    idx, ok = _query_neighbourhoods(p, q)
    got = np.asarray(pfh(jnp.asarray(p), jnp.asarray(n), jnp.asarray(idx), jnp.asarray(ok)))
    assert got.shape == (4, PFH_DIM)
    for row, i in zip(got, q):
        want = ref.pfh_reference(p, n, int(i), R)
        # float32 angles at bin edges can flip a pair into the next bin: 1 pair in ~10^4
        np.testing.assert_allclose(row, want, atol=0.05)
        assert row.sum() == pytest.approx(100.0, rel=1e-5)
    single = np.stack([np.asarray(pfh(jnp.asarray(p), jnp.asarray(n), jnp.asarray(idx[i:i + 1]),
                                      jnp.asarray(ok[i:i + 1])))[0] for i in range(4)])
    np.testing.assert_allclose(got, single, atol=1e-5)


def test_spin_image_matches_reference_under_jit_and_vmap(rng):
    p, n = _patch(rng)
    q = np.array([3, 9, 11])
    idx, ok = _query_neighbourhoods(p, q)
    got = np.asarray(spin_image(jnp.asarray(p), jnp.asarray(n), jnp.asarray(q), jnp.asarray(idx),
                                jnp.asarray(ok), R))
    assert got.shape == (3, SPIN_DIM)
    for row, i in zip(got, q):
        np.testing.assert_allclose(row, ref.spin_image_reference(p, n, int(i), R), atol=2e-5)
    f = jax.vmap(lambda qq, ii, oo: spin_image(jnp.asarray(p), jnp.asarray(n), qq[None], ii[None], oo[None], R)[0])
    np.testing.assert_allclose(np.asarray(f(jnp.asarray(q), jnp.asarray(idx), jnp.asarray(ok))), got, atol=1e-6)


def test_empty_neighbourhoods_give_zeros_not_nan(rng):
    p, n = _patch(rng, 20)
    idx = np.zeros((2, 8), np.int32)
    ok = np.zeros((2, 8), bool)
    ok[0, 0] = True                                             # only the query itself: no pair
    h = np.asarray(pfh(jnp.asarray(p), jnp.asarray(n), jnp.asarray(idx), jnp.asarray(ok)))
    s = np.asarray(spin_image(jnp.asarray(p), jnp.asarray(n), jnp.zeros(2, jnp.int32), jnp.asarray(idx),
                              jnp.asarray(~np.ones((2, 8), bool)), R))
    assert np.isfinite(h).all() and (h == 0).all() and np.isfinite(s).all() and (s == 0).all()


def test_radius_neighbors_with_self_puts_the_query_first(rng):
    p, _ = _patch(rng, 50)
    idx, ok = radius_neighbors(jnp.asarray(p), jnp.ones(50, bool), R, 16, include_self=True)
    assert (np.asarray(idx)[:, 0] == np.arange(50)).all() and np.asarray(ok)[:, 0].all()
