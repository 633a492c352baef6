"""No NaN or inf in any estimator output for an empty cloud, one point, collinear points or a
cloud of pure noise. (A whole run with σ_sensel = 1 cm: tests/test_experiment.py, on the tiny
experiment's program.)"""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tactile_jax.estimation import Observation, best, dead_state

from .clouds import M, PARAMS, Q, ransac_program, step_program


def _clouds(rng):
    line = np.zeros((M, 3), np.float32)
    line[:100] = np.linspace(0, 0.1, 100)[:, None] * np.array([1.0, 0.5, 0.2])
    noise = rng.normal(size=(M, 3)).astype(np.float32) * 0.05
    one = np.zeros((M, 3), np.float32)
    one[0] = [0.01, 0.02, 0.03]
    same = np.tile(np.array([[0.01, 0.0, 0.0]], np.float32), (M, 1))      # every point identical
    n = np.arange(M)
    return {"empty": (np.zeros((M, 3), np.float32), n < 0), "single": (one, n < 1),
            "collinear": (line, n < 100), "noise": (noise, n < 200), "coincident": (same, n < 50)}


def _finite_or_masked(log_w):
    log_w = np.asarray(log_w)
    return not np.isnan(log_w).any() and not (log_w == np.inf).any()


def test_estimators_stay_finite_on_degenerate_clouds(db45, rng):
    # the estimator tests' shared programs (tests/estimation/clouds.py): compiled once
    ransac, f = ransac_program, step_program
    free = jnp.asarray(rng.normal(size=(Q, 3)) * 0.1, jnp.float32)
    for case, (pts, mask) in _clouds(rng).items():
        obs = Observation(jnp.asarray(pts), jnp.asarray(mask), free, jnp.arange(Q) < (0 if case == "empty" else Q))
        h = ransac(db45, jax.random.key(0), obs.contacts, obs.contact_mask)
        assert np.isfinite(np.asarray(h.T_world_obj)).all() and _finite_or_masked(h.log_w), case
        o, T, _ = best(h)
        assert -1 <= int(o) < db45.n_objects and np.isfinite(np.asarray(T)).all(), case
        state = dead_state(PARAMS.n_particles)
        for t in range(2):                                 # from dead, then from whatever it became
            state, info = f(db45, jax.random.key(t), state, obs)
            for leaf in (state.T_world_obj, state.log_w, info.T_world_obj, info.ess, info.icp_iterations):
                assert np.isfinite(np.asarray(leaf)).all(), case
            assert _finite_or_masked(state.score) and _finite_or_masked(info.score), case
            assert ((np.asarray(state.obj) >= -1) & (np.asarray(state.obj) < db45.n_objects)).all(), case
        if case != "noise":
            # no non-collinear triplet of interior points: no hypothesis, answered as "unknown"
            assert int(info.obj) == -1 and int(o) == -1, case


def test_a_cloud_with_no_slots_is_an_empty_cloud(db45):
    """A (0, 3) cloud (was: an IndexError inside Batch RANSAC's gather) means what an all-False
    mask means: both estimators trace (eval_shape: shapes only, nothing compiled) and return
    their usual outputs; a wrong shape is an error naming the argument."""
    from tactile_jax.estimation import batch_ransac, init
    from tactile_jax.geometry.clouds import masked_cloud
    none = (np.zeros((0, 3), np.float32), np.zeros((0,), bool))
    p, m = masked_cloud(*none)
    assert p.shape == (1, 3) and m.shape == (1,) and not bool(m.any())
    h = jax.eval_shape(lambda k: batch_ransac(k, db45, *none, PARAMS.ransac), jax.random.key(0))
    assert h.T_world_obj.shape == (PARAMS.ransac.n_triplets * PARAMS.ransac.n_registrations, 4, 4)
    s = jax.eval_shape(lambda k: init(k, db45, Observation(*none, *none), PARAMS), jax.random.key(0))
    assert s.T_world_obj.shape == (PARAMS.n_particles, 4, 4)
    # the dead state has a stepped state's exact types (no weakly typed leaf), so a jitted step
    # serves both with one program (it compiled twice)
    types = lambda st: [(x.shape, x.dtype, x.weak_type) for x in jax.tree.leaves(st)]
    assert types(jax.eval_shape(lambda: dead_state(PARAMS.n_particles))) == types(s)
    with pytest.raises(ValueError, match=r"batch_ransac: points: a cloud must be \(M, 3\), got shape \(5, 2\)"):
        batch_ransac(jax.random.key(0), db45, np.zeros((5, 2), np.float32), np.ones(5, bool), PARAMS.ransac)
    with pytest.raises(ValueError, match=r"Observation.contacts: the mask must be \(5,\)"):
        init(jax.random.key(0), db45, Observation(np.zeros((5, 3), np.float32), np.ones(4, bool), *none), PARAMS)


def test_per_point_arrays_follow_the_checked_cloud_or_are_refused(db45):
    """A per-point array beside a cloud (grasp ids, free-space clearances) must have one value per
    point: a wrong length is an error naming it, never a silent stand-in; beside a cloud of no
    slots it becomes the one invalid slot's fill. Batch RANSAC and the step check theirs (traced
    only: eval_shape)."""
    import dataclasses
    from tactile_jax.estimation import batch_ransac, init, step
    from tactile_jax.geometry.clouds import per_point
    g = jnp.arange(5, dtype=jnp.int32)
    assert per_point(None, 5, 5, -1, "g") is None and per_point(g, 5, 5, -1, "g") is g
    np.testing.assert_array_equal(np.asarray(per_point(jnp.zeros(0, jnp.int32), 0, 1, -1, "g")), [-1])
    with pytest.raises(ValueError, match=r"g: one value per point, \(6,\), got shape \(5,\)"):
        per_point(g, 6, 6, -1, "g")
    tw = dataclasses.replace(PARAMS.ransac, triplets_within_grasp=True)
    pts, mask = jnp.zeros((M, 3)), jnp.zeros(M, bool)
    key = jax.random.key(0)
    jax.eval_shape(lambda k: batch_ransac(k, db45, pts, mask, tw, jnp.zeros(M, jnp.int32)), key)
    jax.eval_shape(lambda k: batch_ransac(k, db45, jnp.zeros((0, 3)), jnp.zeros(0, bool), tw,
                                          jnp.zeros(0, jnp.int32)), key)
    with pytest.raises(ValueError, match=r"batch_ransac: grasp: one value per point"):
        jax.eval_shape(lambda k: batch_ransac(k, db45, pts, mask, tw, jnp.zeros(M - 1, jnp.int32)), key)
    obs = Observation(pts, mask, jnp.zeros((Q, 3)), jnp.zeros(Q, bool), jnp.zeros(Q - 1), None)
    state = jax.eval_shape(lambda k: init(k, db45, obs._replace(free_clearance=None), PARAMS), key)
    with pytest.raises(ValueError, match=r"Observation\.free_clearance: one value per point"):
        jax.eval_shape(lambda k, s: step(k, s, obs, db45, PARAMS), key, state)
    with pytest.raises(ValueError, match=r"Observation\.contact_grasp: one value per point"):
        jax.eval_shape(lambda k, s: step(k, s, obs._replace(free_clearance=None, contact_grasp=jnp.zeros(3, jnp.int32)),
                                         db45, PARAMS), key, state)
