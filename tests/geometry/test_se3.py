import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from tactile_jax.geometry.se3 import (clamp_change, inverse, kabsch, rotation_angle, so3_exp,
                                        so3_log)


def _random_pose(rng):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.normal(size=3) * 0.1
    return T


def test_kabsch_exact_correspondences_below_1e5(rng):
    """Acceptance: Kabsch on random exact correspondences has error < 1e-5 (batched, jit)."""
    B, N = 512, 20
    Ts = np.stack([_random_pose(rng) for _ in range(B)])
    src = rng.normal(size=(B, N, 3)) * 0.05
    dst = np.einsum("bij,bnj->bni", Ts[:, :3, :3], src) + Ts[:, None, :3, 3]
    got = np.asarray(jax.jit(jax.vmap(kabsch))(jnp.asarray(src, jnp.float32), jnp.asarray(dst, jnp.float32)))
    assert np.abs(got - Ts).max() < 1e-5
    np.testing.assert_allclose(np.linalg.det(got[:, :3, :3]), 1.0, atol=1e-5)
    # vmap equals a stack of single calls
    one = np.stack([np.asarray(jax.jit(kabsch)(jnp.asarray(src[i], jnp.float32), jnp.asarray(dst[i], jnp.float32)))
                    for i in range(4)])
    np.testing.assert_allclose(one, got[:4], atol=1e-6)


def test_kabsch_weighted_matches_scipy_and_triplets(rng):
    for n in (3, 8, 50):
        src = rng.normal(size=(n, 3)) * 0.05
        T = _random_pose(rng)
        dst = src @ T[:3, :3].T + T[:3, 3] + rng.normal(size=(n, 3)) * 0.002
        w = rng.uniform(0.1, 1.0, n)
        if n > 3:
            w[0] = 0.0                                       # a masked pair
        got = np.asarray(kabsch(jnp.asarray(src), jnp.asarray(dst), jnp.asarray(w)))
        # oracle: scipy's weighted align_vectors on centred points (float64)
        cs, cd = (w @ src) / w.sum(), (w @ dst) / w.sum()
        R, _ = Rotation.align_vectors(dst - cd, src - cs, weights=w)
        np.testing.assert_allclose(got[:3, :3], R.as_matrix(), atol=2e-5)
        np.testing.assert_allclose(got[:3, 3], cd - R.as_matrix() @ cs, atol=2e-5)
    assert np.allclose(np.asarray(kabsch(jnp.ones((4, 3)), jnp.ones((4, 3)), jnp.zeros(4))), np.eye(4))


def test_so3_and_clamp(rng):
    w = jnp.asarray(rng.normal(size=3) * 0.7)
    np.testing.assert_allclose(so3_exp(w), Rotation.from_rotvec(np.asarray(w)).as_matrix(), atol=1e-5)
    np.testing.assert_allclose(so3_log(so3_exp(w)), w, atol=1e-5)
    g = jax.grad(lambda v: jnp.sum(so3_exp(v)))(jnp.zeros(3))
    assert np.isfinite(np.asarray(g)).all()
    T_ref = jnp.asarray(_random_pose(rng), jnp.float32)
    big = T_ref @ jnp.asarray(np.block([[Rotation.from_rotvec([0.5, 0, 0]).as_matrix(), np.array([[0.1], [0], [0]])],
                                        [np.zeros((1, 3)), np.ones((1, 1))]]), jnp.float32)
    c = clamp_change(big, T_ref, 0.02, 0.1)
    D = np.asarray(inverse(T_ref) @ c)
    assert abs(float(rotation_angle(jnp.asarray(D[:3, :3]))) - 0.1) < 1e-4
    assert abs(np.linalg.norm(D[:3, 3]) - 0.02) < 1e-5
    small = T_ref @ jnp.asarray(np.block([[Rotation.from_rotvec([0.01, 0, 0]).as_matrix(), np.array([[0.001], [0], [0]])],
                                          [np.zeros((1, 3)), np.ones((1, 1))]]), jnp.float32)
    np.testing.assert_allclose(clamp_change(small, T_ref, 0.02, 0.1), small, atol=1e-5)


def test_so3_log_near_pi_against_scipy(rng):
    """so3_log is exact up to π, where the antisymmetric part vanishes (a 180° flip of a part's
    principal frame is common in part fitting); its result is compared as a rotation, because at
    π the vectors w and −w are the same rotation."""
    f = jax.jit(so3_log)
    for th in (0.0, 1e-6, 1e-3, 1.0, 3.0, np.pi - 0.02, np.pi - 1e-2, np.pi - 1e-3, np.pi - 1e-6, np.pi):
        for _ in range(20):
            a = rng.normal(size=3)
            a /= np.linalg.norm(a)
            R = Rotation.from_rotvec(th * a).as_matrix()
            w = np.asarray(f(jnp.asarray(R, jnp.float32)), np.float64)
            assert np.isfinite(w).all()
            np.testing.assert_allclose(Rotation.from_rotvec(w).as_matrix(), R, atol=5e-5, err_msg=f"θ = {th}")
            assert abs(np.linalg.norm(w) - th) < 5e-4
    for flip in ([1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]):
        w = np.asarray(f(jnp.diag(jnp.asarray(flip))))
        np.testing.assert_allclose(np.abs(w), np.pi * (np.asarray(flip) > 0), atol=1e-6)
