"""The search/model diagnosis of a step (tactile_jax.estimation.diagnosis) against the NumPy
reference: the truth polished by point-to-plane ICP (reference.icp_np) and both scores by
eq. 6 + eq. 10 (reference.log_likelihood_np), on the same evaluation subset; jitted, and vmap
equal to single calls."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tactile_jax.estimation import Observation
from tactile_jax.estimation.batch_ransac import random_valid_subset
from tactile_jax.estimation.diagnosis import truth_and_answer_scores
from tactile_jax.estimation.reference import ReferenceDB, icp_np, log_likelihood_np

from .clouds import PARAMS, M, Q, partial_view

diagnose = jax.jit(lambda db, key, obs, o_t, T_t, o_a, T_a: truth_and_answer_scores(
    key, db, obs, PARAMS, o_t, T_t, o_a, T_a))


def _pose(rng, spread=0.05):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.random(random_state=rng).as_matrix(), rng.uniform(-spread, spread, 3)
    return T


def _case(db, rng, name="mug"):
    o = db.index(name)
    c, cm, T, _, _ = partial_view(db, o, rng, 0.55, M)
    c = np.where(cm[:, None], c + rng.normal(scale=0.001, size=c.shape), 0.0).astype(np.float32)  # ICP has work to do
    free = (T[:3, 3] + rng.normal(scale=0.06, size=(Q, 3))).astype(np.float32)
    fm = rng.random(Q) < 0.5
    return o, T, Observation(jnp.asarray(c), jnp.asarray(cm), jnp.asarray(free), jnp.asarray(fm))


def _reference(ref, key, obs, o, T, p):
    pc, mc = (np.asarray(a) for a in random_valid_subset(key, obs.contacts, obs.contact_mask, p.eval_contacts))
    T_icp, _ = icp_np(ref, o, T, pc, mc, max_iter=p.icp_iter, max_translation=p.icp_max_translation,
                      max_rotation=p.icp_max_rotation)
    c, f = log_likelihood_np(ref, o, T_icp, pc, mc, np.asarray(obs.free), np.asarray(obs.free_mask),
                             p.d_outlier, p.d_thresh, p.lam)
    return c + f, pc, mc


def test_truth_and_answer_scores_match_the_numpy_reference(db45, rng):
    ref = ReferenceDB.from_database(db45)
    key = jax.random.key(3)
    o, T, obs = _case(db45, rng)
    T_off = T @ np.linalg.inv(_pose(rng, 0.0))                       # the right object, a wrong pose
    wrong = db45.index("pitcher")
    for o_a, T_a in ((o, T_off), (wrong, T), (-1, T)):
        s_true, s_ans = (float(x) for x in diagnose(db45, key, obs, o, jnp.asarray(T, jnp.float32),
                                                    o_a, jnp.asarray(T_a, jnp.float32)))
        want_true, pc, mc = _reference(ref, key, obs, o, T, PARAMS)
        # the field's distances are within a few mm of the cKDTree's near the surface: 0.03 in log weight
        assert s_true == pytest.approx(want_true, abs=0.03), (o_a, s_true, want_true)
        if o_a < 0:
            assert s_ans == -np.inf                                  # no answer: scored −inf
            continue
        c, f = log_likelihood_np(ref, o_a, T_a, pc, mc, np.asarray(obs.free), np.asarray(obs.free_mask),
                                 PARAMS.d_outlier, PARAMS.d_thresh, PARAMS.lam)
        assert s_ans == pytest.approx(c + f, abs=0.03), (o_a, s_ans, c + f)
        # the truth fits its own noisy view better than a wrong object or a wrong pose: a miss here
        # would be a search failure
        assert s_true > s_ans


def test_diagnosis_vmaps_over_runs_like_single_calls(db45, rng):
    cases = [_case(db45, rng, n) for n in ("mug", "cuboid")]
    keys = jax.random.split(jax.random.key(5), 2)
    obs = jax.tree.map(lambda *a: jnp.stack(a), *[c[2] for c in cases])
    o = jnp.asarray([c[0] for c in cases])
    T = jnp.asarray(np.stack([c[1] for c in cases]), jnp.float32)
    batched = jax.jit(jax.vmap(lambda k, ob, ot, Tt: truth_and_answer_scores(k, db45, ob, PARAMS, ot, Tt, ot, Tt)))
    got = np.asarray(batched(keys, obs, o, T))
    for b in range(2):
        one = diagnose(db45, keys[b], jax.tree.map(lambda a: a[b], obs), o[b], T[b], o[b], T[b])
        np.testing.assert_allclose(got[:, b], np.asarray(one), rtol=1e-5, atol=1e-5)
    assert np.isfinite(got).all()
