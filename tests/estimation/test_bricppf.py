"""BRICPPF (Algorithm 1): recognition on a fixed noise-free observation, no recompiles, batch
independence of runs, and clear errors for bad parameters."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

from tactile_jax.estimation.bricppf import BRICPPFParams, Observation, init, step

from .clouds import M, PARAMS, Q, STEP_TRACES, init_program, partial_view, step_program


def _observation(db, o, rng):
    c, m, T, P, d = partial_view(db, o, rng, 0.55, M)
    # free space: points well away from the object, in front of the explored side
    q = (T[:3, :3] @ (P.mean(0) + 0.15 * d) + T[:3, 3])[None] + rng.normal(size=(Q, 3)) * 0.02
    obs = Observation(jnp.asarray(c), jnp.asarray(m),
                      jnp.asarray(q, jnp.float32), jnp.ones(Q, bool))
    return obs, T


def _adds(db, o, T_a, T_b):
    P = np.asarray(db.fine_points)[o][np.asarray(db.fine_mask)[o]]
    a = P @ T_a[:3, :3].T + T_a[:3, 3]
    b = P @ T_b[:3, :3].T + T_b[:3, 3]
    return cKDTree(b).query(a)[0].mean()


def test_bricppf_recognises_and_never_recompiles(db45, rng):
    o = db45.index("pitcher")
    obs, T = _observation(db45, o, rng)
    state = init_program(db45, jax.random.key(0), obs)
    traces = STEP_TRACES[0]
    for t in range(3):
        state, info = step_program(db45, jax.random.fold_in(jax.random.key(1), t), state, obs)
    assert STEP_TRACES[0] <= traces + 1                     # one program for every step (none if shared)
    for leaf in jax.tree.leaves(state):
        assert np.isfinite(np.asarray(leaf)[np.isfinite(np.asarray(leaf))]).all()
    assert np.isfinite(np.asarray(state.log_w)).all()
    np.testing.assert_allclose(np.exp(np.asarray(state.log_w)).sum(), 1.0, atol=1e-5)
    assert int(info.obj) == o
    assert _adds(db45, o, T, np.asarray(info.T_world_obj)) < 5e-3
    assert float(info.ess) >= 1.0


def test_runs_do_not_depend_on_their_batch(db45, rng):
    """Run 1 (sphere) batched with a nut run and with a cuboid run: identical results."""
    obs_a, _ = _observation(db45, db45.index("nut"), rng)
    obs_b, T_b = _observation(db45, db45.index("sphere"), rng)
    obs_c, _ = _observation(db45, db45.index("cuboid"), rng)
    base = jax.random.key(7)

    def run(db, run_id, obs):
        k_init, k_step = jax.random.split(jax.random.fold_in(base, run_id))
        s = init(k_init, db, obs, PARAMS)
        s, info = step(k_step, s, obs, db, PARAMS)
        return info.obj, info.T_world_obj, s.obj

    f = jax.jit(jax.vmap(run, in_axes=(None, 0, 0)))
    stack = lambda x, y: jax.tree.map(lambda a, b: jnp.stack([a, b]), x, y)
    with_a = f(db45, jnp.arange(2), stack(obs_a, obs_b))
    with_c = f(db45, jnp.arange(2), stack(obs_c, obs_b))
    for x, y in zip(with_a, with_c):
        np.testing.assert_array_equal(np.asarray(x)[1], np.asarray(y)[1])
    # unbatched, through the shared init and step programs (compiled once for the estimator
    # tests): the same object, the pose up to round-off
    k_init, k_step = jax.random.split(jax.random.fold_in(base, 1))
    _, info = step_program(db45, k_step, init_program(db45, k_init, obs_b), obs_b)
    alone = (info.obj, info.T_world_obj)
    assert int(alone[0]) == int(with_a[0][1]) == db45.index("sphere")
    assert _adds(db45, db45.index("sphere"), np.asarray(alone[1]), np.asarray(with_a[1][1])) < 1e-3


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="psi"):
        BRICPPFParams(psi=1.5)
    with pytest.raises(ValueError, match="n_particles"):
        BRICPPFParams(n_particles=0)


def test_a_step_with_grasp_options_reads_the_clouds_grasp_ids(db45):
    """The step hands the observation's grasp ids to Batch RANSAC's triplets and to the wrist
    correction (traced only: jax.eval_shape, nothing compiles), and refuses either option on an
    observation without them."""
    import dataclasses
    p = dataclasses.replace(PARAMS, ransac=dataclasses.replace(PARAMS.ransac, triplets_within_grasp=True))
    obs = Observation(jnp.zeros((M, 3)), jnp.zeros(M, bool), jnp.zeros((Q, 3)), jnp.zeros(Q, bool),
                      None, jnp.full(M, -1, jnp.int32))
    key = jax.random.key(0)
    state = jax.eval_shape(lambda k, d, o: init(k, d, o, p), key, db45, obs)
    new, info = jax.eval_shape(lambda k, s, o, d: step(k, s, o, d, p), key, state, obs, db45)
    assert info.obj.shape == () and new.obj.shape == state.obj.shape
    with pytest.raises(ValueError, match=r"ransac\.triplets_within_grasp: the cloud carries no grasp ids"):
        jax.eval_shape(lambda k, s, o, d: step(k, s, o, d, p), key, state, obs._replace(contact_grasp=None), db45)
    # the wrist correction reads the evaluation contacts' grasps the same way
    w = dataclasses.replace(PARAMS, wrist_correction=True)
    new, info = jax.eval_shape(lambda k, s, o, d: step(k, s, o, d, w), key, state, obs, db45)
    assert info.score.shape == () and new.score.shape == state.score.shape
    with pytest.raises(ValueError, match=r"estimator\.wrist_correction: the contacts carry no grasp ids"):
        jax.eval_shape(lambda k, s, o, d: step(k, s, o, d, w), key, state, obs._replace(contact_grasp=None), db45)


def test_rescore_top_draws_new_particles_from_the_best_hypotheses_by_eq6(db45, rng):
    """With ``rescore_top`` = M every particle that lines 11-14 take from Batch RANSAC is one of
    its M best hypotheses by eq. 6 (here M = 4 of the shared tiny configuration's hypotheses),
    weighed as a particle (a finite eq. 6 × eq. 10 score), and the step still recognises the
    object; M above the hypothesis count is a valid setting (traced only)."""
    import dataclasses
    from tactile_jax.estimation.bricppf import step_with_hypotheses
    o = db45.index("pitcher")
    obs, T = _observation(db45, o, rng)
    state = init_program(db45, jax.random.key(0), obs)
    p = dataclasses.replace(PARAMS, rescore_top=4)
    new, info, h = jax.jit(lambda k, s, ob, d: step_with_hypotheses(k, s, ob, d, p))(jax.random.key(3), state, obs, db45)
    top = np.argsort(-np.asarray(h.log_w))[:4]
    n_new = p.n_particles - p.n_keep
    T_new, T_top = np.asarray(new.T_world_obj)[-n_new:], np.asarray(h.T_world_obj)[top]
    for i in range(n_new):
        match = [j for j in range(4) if int(new.obj[-n_new + i]) == int(h.obj[top[j]])
                 and np.allclose(T_new[i], T_top[j], atol=1e-6)]
        assert match, i
    assert np.isfinite(np.asarray(new.score)[-n_new:]).all()
    assert int(info.obj) == o and _adds(db45, o, T, np.asarray(info.T_world_obj)) < 5e-3
    big = dataclasses.replace(PARAMS, rescore_top=10 ** 6)
    out = jax.eval_shape(lambda k, s, ob, d: step(k, s, ob, d, big), jax.random.key(3), state, obs, db45)
    assert out[0].obj.shape == state.obj.shape
    with pytest.raises(ValueError, match="rescore_top"):
        BRICPPFParams(rescore_top=-1)


def test_icp_contacts_fits_a_random_subset_and_recovers_the_pose(db45, rng):
    """``icp_contacts`` = k: a particle's ICP (:func:`polish`) is ICP on the first k evaluation
    contacts, which are k of the valid ones (equal, up to round-off, to calling ICP on those k
    points), and on a clean partial view of the pitcher moved by 1.6 cm and 8° it brings the
    pose as close to the truth as ICP on all of them does (each within 0.5 mm ADD-S, from 5+ mm);
    one program holds the three fits (the database an argument, not a constant)."""
    import dataclasses
    from tactile_jax.estimation.bricppf import evaluation_contacts, polish
    from tactile_jax.estimation.icp import icp
    from tactile_jax.geometry.se3 import make_pose, so3_exp
    o = db45.index("pitcher")
    obs, T = _observation(db45, o, rng)
    sub = dataclasses.replace(PARAMS, icp_contacts=64)
    with pytest.raises(ValueError, match=r"estimator\.icp_contacts: must be ≥ 0"):
        BRICPPFParams(icp_contacts=-1)
    axis = np.array([0.6, -0.8, 0.0])
    T0 = jnp.asarray(T, jnp.float32) @ make_pose(so3_exp(jnp.asarray(np.radians(8.0) * axis, jnp.float32)),
                                                 jnp.asarray([0.01, -0.01, 0.008], jnp.float32))

    @jax.jit
    def fits(db, ob, T_start):
        pc, mc, gc = evaluation_contacts(jax.random.key(5), ob, sub)
        T_all, _ = polish(db, PARAMS, jnp.int32(o), T_start, pc, mc, gc)
        T_sub, info = polish(db, sub, jnp.int32(o), T_start, pc, mc, gc)
        T_ref, _ = icp(db.field, db.fine_points, jnp.int32(o), T_start, pc[:64], mc[:64], db.fine_normals,
                       max_iter=PARAMS.icp_iter, max_translation=PARAMS.icp_max_translation,
                       max_rotation=PARAMS.icp_max_rotation)
        return T_all, T_sub, T_ref, info.inliers, jnp.sum(mc[:64])

    T_all, T_sub, T_ref, inliers, valid = (np.asarray(a) for a in fits(db45, obs, T0))
    assert int(valid) == 64 and int(inliers) <= 64      # 64 valid points, and ICP saw only those
    np.testing.assert_allclose(T_sub, T_ref, atol=1e-5)
    assert _adds(db45, o, T, np.asarray(T0)) > 5e-3
    assert _adds(db45, o, T, T_all) < 0.5e-3 and _adds(db45, o, T, T_sub) < 0.5e-3


def test_focus_share_starts_the_registrations_from_the_particles_objects(db45, rng):
    """BRICPPF hands Batch RANSAC the objects its live particles hold: with every particle on the
    mug and ``ransac.focus_share`` = 1, every valid hypothesis of the step is of the mug, with
    0 they come from several objects, and both run in one compiled program (the share is
    traced); Batch RANSAC alone, which has no particles, refuses a share by name."""
    import dataclasses
    from tactile_jax.estimation.bricppf import ParticleState, step_with_hypotheses
    from tactile_jax.config import ConfigError
    from tactile_jax.experiment.config import estimator_run_config
    o = db45.index("pitcher")
    obs, T = _observation(db45, o, rng)
    mug, n = db45.index("mug"), PARAMS.n_particles
    state = ParticleState(jnp.full(n, mug, jnp.int32), jnp.tile(jnp.asarray(T, jnp.float32), (n, 1, 1)),
                          jnp.full(n, -np.log(n), jnp.float32), jnp.zeros(n, jnp.float32))
    traces = [0]

    def f(k, s, ob, d, p):
        traces[0] += 1
        return step_with_hypotheses(k, s, ob, d, p)

    prog = jax.jit(f)
    base = dataclasses.replace(PARAMS.ransac, prune_per_object=True, geometric_registrations=-1)
    objs = {}
    for share in (1.0, 0.0):
        p = dataclasses.replace(PARAMS, ransac=dataclasses.replace(base, focus_share=share))
        _, _, h = prog(jax.random.key(3), state, obs, db45, p)
        ok = np.isfinite(np.asarray(h.log_w))
        assert ok.sum() > 10
        objs[share] = set(np.asarray(h.obj)[ok].tolist())
    assert objs[1.0] == {mug} and len(objs[0.0]) > 1
    assert traces[0] == 1
    with pytest.raises(ConfigError, match=r"estimator\.ransac\.focus_share"):
        estimator_run_config({"name": "batch_ransac", "case": "a", "ransac": {"focus_share": 0.5}}, 2, "random", 1)
    with pytest.raises(ConfigError, match=r"estimator\.ransac\.focus_share: Batch RANSAC alone"):
        estimator_run_config({"name": "batch_ransac", "case": "a",
                              "ransac": {"focus_share": 0.5, "prune_per_object": True}}, 2, "random", 1)
    from tactile_jax.runs import RunConfig                       # and from Python, not only a config file
    with pytest.raises(ValueError, match=r"estimator\.ransac\.focus_share: Batch RANSAC alone"):
        RunConfig(estimator="batch_ransac", bricppf=dataclasses.replace(
            PARAMS, ransac=dataclasses.replace(base, focus_share=0.5)))


def test_transfer_lends_the_best_particles_pose_to_its_shape_neighbours(db45, rng):
    """``transfer_top``: particles all on can_soda at the pose of the true object, the
    cylinder_r3_h12 (can_soda's nearest shape neighbour, 5.7 mm apart in their frames). The
    candidates are, for each of the J best objects the particles hold, its K neighbours at its
    best particle's pose polished by ICP; the true cylinder's candidate outscores every particle
    and lies within 2 mm ADD-S of the truth; an unknown neighbour gives −inf; the table must
    be there and wide enough (a clear error otherwise)."""
    import dataclasses
    from tactile_jax.estimation.bricppf import contact_free_weight, evaluation_contacts, transfer_candidates
    db = db45.with_neighbours(4)
    a, b, c = db.index("can_soda"), db.index("cylinder_r3_h12"), db.index("pitcher")
    assert b in np.asarray(db.neighbours)[a].tolist()
    obs, T = _observation(db, b, rng)
    p = dataclasses.replace(PARAMS, transfer_top=2, transfer_k=4)
    pc, mc, _ = evaluation_contacts(jax.random.key(0), obs, p)
    n = p.n_particles
    obj = jnp.asarray([a] * (n - 2) + [c, c], jnp.int32)
    Ts = jnp.tile(jnp.asarray(T, jnp.float32), (n, 1, 1))
    score = jax.vmap(lambda o_, T_: contact_free_weight(db, p, o_, T_, pc, mc, obs))(obj, Ts)
    cand = jax.jit(lambda d, s: transfer_candidates(d, p, obj, Ts, s, pc, mc, obs, None))
    o_c, T_c, s_c = (np.asarray(x) for x in cand(db, score))
    assert o_c.shape == (8,) and T_c.shape == (8, 4, 4)
    assert np.asarray(score)[:n - 2].max() > np.asarray(score)[n - 2:].max()    # can_soda leads, pitcher next
    np.testing.assert_array_equal(o_c, np.concatenate([np.asarray(db.neighbours)[a], np.asarray(db.neighbours)[c]]))
    k = int(np.nonzero(o_c == b)[0][0])
    assert s_c[k] > float(np.max(np.asarray(score)))
    assert _adds(db, b, T, T_c[k]) < 2e-3
    # the same with the cylinder unknown: its candidate is gone, the others stay
    _, _, s_u = (np.asarray(x) for x in cand(db.without("cylinder_r3_h12"), score))
    assert s_u[k] == -np.inf and np.isfinite(np.delete(s_u, k)).sum() == np.isfinite(np.delete(s_c, k)).sum()
    with pytest.raises(ValueError, match="with_neighbours"):
        transfer_candidates(db45, p, obj, Ts, score, pc, mc, obs, None)
    with pytest.raises(ValueError, match="transfer_k"):
        transfer_candidates(db, dataclasses.replace(p, transfer_k=5), obj, Ts, score, pc, mc, obs, None)
    with pytest.raises(ValueError, match="rescore_top"):
        BRICPPFParams(transfer_top=2, rescore_top=0)


def test_a_step_with_transfer_draws_from_ransac_and_the_lent_poses(db45, rng):
    """The transfer inside :func:`step` (an integration check: Batch RANSAC may propose the
    cylinder as well): from particles that all hold can_soda at the true cylinder's pose, the
    step's answer is the cylinder at its pose; with the cylinder unknown no particle holds it."""
    import dataclasses
    db = db45.with_neighbours(4)
    a, b = db.index("can_soda"), db.index("cylinder_r3_h12")
    obs, T = _observation(db, b, rng)
    p = dataclasses.replace(PARAMS, transfer_top=2, transfer_k=4)
    n = p.n_particles
    from tactile_jax.estimation.bricppf import ParticleState
    state = ParticleState(jnp.full(n, a, jnp.int32), jnp.tile(jnp.asarray(T, jnp.float32), (n, 1, 1)),
                          jnp.full(n, -np.log(n), jnp.float32), jnp.zeros(n, jnp.float32))
    run = jax.jit(lambda k, s, o, d: step(k, s, o, d, p))
    new, info = run(jax.random.key(5), state, obs, db)
    assert int(info.obj) == b and _adds(db, b, T, np.asarray(info.T_world_obj)) < 2e-3
    new_u, info_u = run(jax.random.key(5), state, obs, db.without("cylinder_r3_h12"))
    assert b not in np.asarray(new_u.obj).tolist() and int(info_u.obj) != b
