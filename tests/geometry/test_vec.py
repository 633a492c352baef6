"""geometry.vec: the per-coordinate 3-vector kernels against NumPy and SciPy, under jit and vmap."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.distance import cdist

from tactile_jax.geometry import vec


def test_dot_cross_in_frame_and_sq_distances_match_numpy_and_scipy(rng):
    a = rng.normal(size=(7, 50, 3)).astype(np.float32)
    b = rng.normal(size=(7, 50, 3)).astype(np.float32)
    c = rng.normal(size=(7, 80, 3)).astype(np.float32)
    dot = jax.jit(lambda x, y: vec.dot(vec.xyz(x), vec.xyz(y)))
    cross = jax.jit(lambda x, y: jnp.stack(vec.cross(vec.xyz(x), vec.xyz(y)), -1))
    sq = jax.jit(jax.vmap(vec.sq_distances))
    np.testing.assert_allclose(dot(a, b), np.einsum("...i,...i", a.astype(np.float64), b), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(cross(a, b), np.cross(a.astype(np.float64), b), rtol=1e-5, atol=1e-5)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0].astype(np.float32)
    in_frame = jax.jit(lambda x, R: jnp.stack(vec.in_frame(vec.xyz(x), R), -1))
    np.testing.assert_allclose(in_frame(a, R), a.astype(np.float64) @ R, rtol=1e-5, atol=1e-5)
    d2 = np.asarray(sq(a, c))
    assert d2.shape == (7, 50, 80)
    for i in range(7):
        np.testing.assert_allclose(d2[i], cdist(a[i].astype(np.float64), c[i], "sqeuclidean"), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(d2[i], vec.sq_distances(jnp.asarray(a[i]), jnp.asarray(c[i])), rtol=1e-6)   # vmap = single
