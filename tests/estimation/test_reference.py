"""The JAX estimator kernels against the NumPy/SciPy reference of tactile_jax.estimation.reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tactile_jax.estimation.batch_ransac import RansacParams, batch_ransac, best
from tactile_jax.estimation.bricppf import BRICPPFParams, Observation, ParticleState, step, temper
from tactile_jax.estimation.icp import icp
from tactile_jax.estimation.likelihood import log_contact_likelihood, log_free_likelihood
from tactile_jax.estimation.reference import (ReferenceDB, batch_ransac_np, bricppf_step_np, cloud_features_np,
                                              icp_np, kabsch_np, log_likelihood_np, temper_np)
from tactile_jax.geometry.se3 import kabsch

from .clouds import partial_view


@pytest.fixture(scope="module")
def ref45(db45):
    return ReferenceDB.from_database(db45)


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _adds(P, T_a, T_b):
    """ADD-S: a partial view may not show what breaks an object's symmetry."""
    return cKDTree(P @ T_b[:3, :3].T + T_b[:3, 3]).query(P @ T_a[:3, :3].T + T_a[:3, 3])[0].mean()


def _add(P, T_a, T_b):
    return np.linalg.norm((P @ T_a[:3, :3].T + T_a[:3, 3]) - (P @ T_b[:3, :3].T + T_b[:3, 3]), axis=1).mean()


@pytest.mark.parametrize("batch", [(7,), (3, 5)])
def test_likelihoods_equal_the_reference_to_1e4(db45, ref45, rng, batch):
    """Same field lookup, two implementations: relative agreement 1e-4 (float32 against float64),
    for points on, near and far (up to 40 cm) from the object, under jit and across batch shapes."""
    B = int(np.prod(batch))
    C, Q = 150, 90
    objs = rng.integers(0, db45.n_objects, B)
    Ts = np.stack([_pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.05)
                   for _ in range(B)])
    scale = rng.choice([0.01, 0.05, 0.15, 0.4], size=(B, 1, 1))
    contacts = rng.normal(size=(B, C, 3)) * scale + Ts[:, None, :3, 3]
    free = rng.normal(size=(B, Q, 3)) * 0.05 + Ts[:, None, :3, 3]
    cm, qm = rng.random((B, C)) < 0.8, rng.random((B, Q)) < 0.8
    # the fields an argument, not constants folded into the program (a shorter compile)
    f = jax.jit(lambda fld, *a: jnp.vectorize(lambda o, T, c, m, q, n: jnp.stack([
        log_contact_likelihood(fld, o, T, c, m, 0.2),
        log_free_likelihood(fld, o, T, q, n, 0.02, 0.02)]),
        signature="(),(4,4),(c,3),(c),(q,3),(q)->(2)")(*a))
    rs = lambda a, tail: jnp.asarray(a.reshape(batch + tail))
    got = np.asarray(f(db45.field, rs(objs, ()), rs(Ts.astype(np.float32), (4, 4)),
                       rs(contacts.astype(np.float32), (C, 3)), rs(cm, (C,)),
                       rs(free.astype(np.float32), (Q, 3)), rs(qm, (Q,)))).reshape(B, 2)
    # float32 inputs for both, so only the arithmetic differs
    c32, q32, T32 = contacts.astype(np.float32), free.astype(np.float32), Ts.astype(np.float32)
    want = np.array([log_likelihood_np(ref45, objs[b], T32[b], c32[b], cm[b], q32[b], qm[b], 0.2, 0.02, 0.02,
                                       distance="field") for b in range(B)])
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)
    assert np.isfinite(got).all()


def test_kabsch_equals_svd_reference(rng):
    for _ in range(20):
        src = rng.normal(size=(12, 3))
        T = _pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
        dst = src @ T[:3, :3].T + T[:3, 3] + rng.normal(size=(12, 3)) * 0.01
        w = rng.random(12)
        got = np.asarray(kabsch(jnp.asarray(src, jnp.float32), jnp.asarray(dst, jnp.float32),
                                jnp.asarray(w, jnp.float32)))
        np.testing.assert_allclose(got, kabsch_np(src, dst, w), atol=2e-5)


def test_icp_agrees_with_the_ckdtree_reference(db45, ref45, rng):
    """Both ICPs from the same 1 cm / 10° perturbation land within 1 mm of each other."""
    f = jax.jit(lambda db, o, T, c, m: icp(db.field, db.fine_points, o, T, c, m, db.fine_normals)[0])
    for name in ("pitcher", "cuboid", "nut", "mug"):
        o = db45.index(name)
        c, m, T, P, _ = partial_view(db45, o, rng, 0.5, 512)
        d = rng.normal(size=3)
        D = _pose(Rotation.from_rotvec(np.radians(10) * d / np.linalg.norm(d)).as_matrix(),
                  0.01 * rng.normal(size=3) / np.sqrt(3))
        T0 = T @ D
        T_jax = np.asarray(f(db45, o, jnp.asarray(T0, jnp.float32), jnp.asarray(c), jnp.asarray(m)))
        T_np, _ = icp_np(ref45, o, T0, c, m)
        assert _add(P, T_jax, T_np) < 1e-3, name
        assert _add(P, T_np, T) < 1e-3, name


def test_batch_ransac_reference_and_jax_find_the_same_answer(db45, ref45):
    """Both implementations recognise 50 % views of each object in at least half of their draws:
    the right object at the true pose (ADD-S < 5 mm).

    The cuboid is not among the objects: with this small search (10 x 100) a 50 % view of it (two
    faces and their edge) also fits the triangular prism's right-angle edges: measured on four
    such views, the JAX side named the cuboid in 9 of 18 draws and the NumPy reference in 7 of 11,
    and which of them lost a near tie on one view changed with round-off (XLA's optimisation
    level, the database as an argument). That is a property of the view and the search size, not
    a disagreement of the two implementations. test_batch_ransac.py measures recognition itself,
    at a larger search (N = 50, R = 200). The mug is left out for the same reason: a 50 % view of
    its side ties with the pitcher (the best log weights of both within 1e-3), and on one machine
    (2026-12-18) the NumPy side was right in 1 of its 4 draws at commits where it had been right
    in at least 2 before (in 8 draws: JAX 3 of 6, NumPy 3 of 8).
    """
    # the ICP polish of the best triplet poses is what makes 4.5 mm coarse matches precise
    params = RansacParams(n_triplets=10, n_registrations=100, refine_top=16)
    # the database an argument, not a constant folded into the program: a first call of 7 s, not 12 s
    f = jax.jit(lambda db, k, c, m: best(batch_ransac(k, db, c, m, params)))
    for i, name in enumerate(("pitcher", "teapot", "nut")):
        o = db45.index(name)
        jax_right, np_right = 0, 0
        for v in range(2):
            c, m, T, P, _ = partial_view(db45, o, np.random.default_rng(100 + 2 * i + v), 0.5, 2048)
            for k in range(3):
                o_jax, T_jax, _ = f(db45, jax.random.key(100 * i + 10 * v + k), jnp.asarray(c), jnp.asarray(m))
                jax_right += int(o_jax) == o and _adds(P, np.asarray(T_jax), T) < 5e-3
            feats = cloud_features_np(np.asarray(c, np.float64)[np.asarray(m, bool)], params)
            for k in range(2):
                ho, hT, hw = batch_ransac_np(np.random.default_rng(100 * i + 10 * v + k), ref45, c, m, params,
                                             features=feats)
                b = int(np.argmax(hw))
                np_right += ho[b] == o and _adds(P, hT[b], T) < 5e-3
        assert jax_right >= 3 and np_right >= 2, (name, jax_right, np_right)


def test_bricppf_step_reference_and_jax_agree(db45, ref45, rng):
    """From particles near the truth mixed with wrong objects, one step of each recognises the
    object at the same pose (within 3 mm ADD)."""
    params = BRICPPFParams(n_particles=16, ransac=RansacParams(n_triplets=6, n_registrations=60, refine_top=2),
                           eval_contacts=256)
    o = db45.index("pitcher")
    c, m, T, P, d = partial_view(db45, o, rng, 0.5, 1024)
    q = (T[:3, :3] @ (P.mean(0) + 0.15 * d) + T[:3, 3])[None] + rng.normal(size=(32, 3)) * 0.02
    n = params.n_particles
    objs = np.where(np.arange(n) < n // 2, o, rng.integers(0, db45.n_objects, n))
    Ts = np.stack([T @ _pose(Rotation.from_rotvec(rng.normal(size=3) * 0.05).as_matrix(), rng.normal(size=3) * 0.005)
                   for _ in range(n)])
    score = np.zeros(n)
    state = ParticleState(jnp.asarray(objs, jnp.int32), jnp.asarray(Ts, jnp.float32), jnp.full(n, -np.log(n)),
                          jnp.asarray(score, jnp.float32))
    obs = Observation(jnp.asarray(c), jnp.asarray(m), jnp.asarray(q, jnp.float32), jnp.ones(len(q), bool))
    _, info = jax.jit(lambda db, k, s, ob: step(k, s, ob, db, params))(db45, jax.random.key(3), state, obs)
    _, (o_np, T_np) = bricppf_step_np(np.random.default_rng(3), objs, Ts, score, c, m, q, np.ones(len(q), bool),
                                      ref45, params)
    assert int(info.obj) == o and o_np == o
    assert _adds(P, np.asarray(info.T_world_obj), T_np) < 3e-3
    assert _adds(P, T_np, T) < 3e-3


@pytest.mark.parametrize("spread", [1e-5, 1e-3, 0.1, 30.0])
def test_tempering_equals_the_scipy_root_and_reaches_the_target_ess(rng, spread):
    """β from bisection equals SciPy's root; the tempered ESS is the target (or β = 1 when the
    weights are already peaked); −inf entries stay −inf; batched under jit like single calls."""
    n, n_draws, frac = 3000, 20, 0.5
    lw = np.stack([-spread * rng.exponential(size=n) for _ in range(3)]).astype(np.float32)
    lw[:, :100] = -np.inf
    got = np.asarray(jax.jit(jax.vmap(lambda a: temper(a, n_draws, frac)))(jnp.asarray(lw)))
    for b in range(3):
        want = temper_np(lw[b], n_draws, frac)
        assert np.array_equal(np.isinf(got[b]), np.isinf(lw[b]))
        ok = np.isfinite(want)
        np.testing.assert_allclose(got[b][ok], want[ok], rtol=1e-3, atol=1e-6)
        single = np.asarray(jax.jit(lambda a: temper(a, n_draws, frac))(jnp.asarray(lw[b])))
        np.testing.assert_allclose(got[b], single, rtol=1e-5)   # reduction order only
        w = np.exp(want[ok] - want[ok].max())
        w /= w.sum()
        ess = 1.0 / np.sum(w * w)
        x = lw[b][ok] - lw[b][ok].max()
        w1 = np.exp(x) / np.exp(x).sum()
        if 1.0 / np.sum(w1 * w1) > frac * n_draws:
            assert ess == pytest.approx(frac * n_draws, rel=1e-3)
        else:                                                 # already peaked: the paper's weights
            np.testing.assert_allclose(want[ok], x, rtol=1e-9)
    assert np.array_equal(np.asarray(temper(jnp.asarray(lw[0]), n_draws, 0.0)), lw[0])  # off
