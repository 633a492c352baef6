"""The search/model diagnosis of a step (tactile_jax.estimation.diagnosis) against the NumPy
reference: the truth polished by point-to-plane ICP (reference.icp_np) and both scores by
eq. 6 + eq. 10 (reference.log_likelihood_np), on the same evaluation subset; which Batch RANSAC
hypotheses are near the truth (cKDTree of the true surface) and their ranks; jitted, and vmap
equal to single calls."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tactile_jax.estimation import Observation
from tactile_jax.estimation.batch_ransac import propose_triplets, random_valid_subset
from tactile_jax.estimation import Hypotheses
from tactile_jax.estimation.diagnosis import near_truth, proposal_ranks, triplet_recall, truth_and_answer_scores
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
        s_true, s_ans, fit = diagnose(db45, key, obs, o, jnp.asarray(T, jnp.float32), o_a, jnp.asarray(T_a, jnp.float32))
        s_true, s_ans, fit = float(s_true), float(s_ans), np.asarray(fit)
        want_true, pc, mc = _reference(ref, key, obs, o, T, PARAMS)
        # the field's distances are within a few mm of the cKDTree's near the surface: 0.03 in log weight
        assert s_true == pytest.approx(want_true, abs=0.03), (o_a, s_true, want_true)
        if o_a < 0:
            assert s_ans == -np.inf and (fit == np.inf).all()        # no answer: scored −inf, fit +inf
            continue
        c, f = log_likelihood_np(ref, o_a, T_a, pc, mc, np.asarray(obs.free), np.asarray(obs.free_mask),
                                 PARAMS.d_outlier, PARAMS.d_thresh, PARAMS.lam)
        assert s_ans == pytest.approx(c + f, abs=0.03), (o_a, s_ans, c + f)
        # the answer's fit: RMS (d_outlier · sqrt(−log eq. 6)), 90th percentile and maximum of the
        # capped contact distances (cKDTree of the fine cloud; the field is within a cell of it)
        T_obj = np.linalg.inv(T_a)
        p_obj = np.asarray(pc)[np.asarray(mc)] @ T_obj[:3, :3].T + T_obj[:3, 3]
        d = np.minimum(cKDTree(np.asarray(ref.fine[o_a])).query(p_obj)[0], PARAMS.d_outlier)
        want = [np.sqrt(np.mean(d ** 2)), np.quantile(d, 0.9, method="inverted_cdf"), d.max()]
        np.testing.assert_allclose(fit[:3], want, atol=0.002)
        assert fit[0] == pytest.approx(PARAMS.d_outlier * np.sqrt(-c), abs=0.002)
        assert fit[0] <= fit[2] and fit[1] <= fit[2]
        assert fit[3] == np.inf                      # no grasp ids in the cloud: no wrist-corrected fit
        # the truth fits its own noisy view better than a wrong object or a wrong pose: a miss here
        # would be a search failure
        assert s_true > s_ans


def test_diagnosis_vmaps_over_runs_like_single_calls(db45, rng):
    cases = [_case(db45, rng, n) for n in ("mug", "cuboid")]
    keys = jax.random.split(jax.random.key(5), 2)
    obs = jax.tree.map(lambda *a: jnp.stack(a), *[c[2] for c in cases])
    o = jnp.asarray([c[0] for c in cases])
    T = jnp.asarray(np.stack([c[1] for c in cases]), jnp.float32)
    batched = jax.jit(jax.vmap(lambda db, k, ob, ot, Tt: truth_and_answer_scores(k, db, ob, PARAMS, ot, Tt, ot, Tt),
                               in_axes=(None, 0, 0, 0, 0)))
    got = [np.asarray(x) for x in batched(db45, keys, obs, o, T)]
    for b in range(2):
        one = diagnose(db45, keys[b], jax.tree.map(lambda a: a[b], obs), o[b], T[b], o[b], T[b])
        for g, x in zip(got, one):
            np.testing.assert_allclose(g[b], np.asarray(x), rtol=1e-5, atol=1e-5)
    assert all(np.isfinite(g).all() for g in got[:2]) and np.isfinite(got[2][:, :3]).all()


def test_the_wrist_corrected_fit_matches_a_numpy_oracle(db45, rng):
    """answer_fit's fourth statistic: three grasps' contacts on the cuboid, each grasp shifted by
    its own wrist offset (3-4 mm, the underwater profile's scale). The plain RMS sees the offsets;
    the wrist-corrected RMS equals a NumPy oracle (each grasp's MAP point-to-plane shift from
    cKDTree nearest points and normals, twice, then the capped cKDTree distances' RMS) to the
    field's error, falls to about the field's error on the true object, and stays large on a
    wrong object at the same pose, which no shift within the prior makes fit; jitted, vmap over
    answers equals single calls, and without grasp ids it is +inf."""
    from tactile_jax.estimation import answer_fit
    s_pt, s_w, d_out = PARAMS.point_sigma, PARAMS.wrist_sigma, PARAMS.d_outlier
    kappa = s_pt ** 2 / s_w ** 2
    fit = jax.jit(lambda db, o, T, p, m, g: answer_fit(db, o, T, p, m, d_out, g, s_pt, s_w))
    o, wrong = db45.index("cuboid"), db45.index("cylinder_r4_h10")
    ok = np.asarray(db45.fine_mask[o])
    fine, nrm = np.asarray(db45.fine_points[o])[ok], np.asarray(db45.fine_normals[o])[ok]
    T = _pose(rng, 0.05).astype(np.float32)
    sel = rng.choice(len(fine), 240, replace=False)
    grasp = np.repeat(np.arange(3, dtype=np.int32), 80)
    shift = np.array([[0.003, -0.002, 0.001], [-0.002, 0.003, 0.0], [0.0, 0.002, -0.003]])
    p_obj = fine[sel] + shift[grasp]
    p_world = (p_obj @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
    mask = np.ones(240, bool)
    mask[-6:] = False                                               # padded slots
    args = (jnp.asarray(T), jnp.asarray(p_world), jnp.asarray(mask))
    got = np.asarray(fit(db45, o, *args, jnp.asarray(grasp)))
    # the oracle: two MAP shifts per grasp, each from the nearest points of the shifted contacts
    tree, p = cKDTree(fine), p_obj.copy()
    for _ in range(2):
        d, j = tree.query(p)
        q, n = fine[j], nrm[j]
        r = np.sum((q - p) * n, -1)
        for g in range(3):
            m = (grasp == g) & mask & (d < 0.03)
            p[grasp == g] += np.linalg.solve(n[m].T @ n[m] + kappa * np.eye(3), n[m].T @ r[m])
    d_plain = np.minimum(tree.query(p_obj)[0], d_out)[mask]
    d_wrist = np.minimum(tree.query(p)[0], d_out)[mask]
    assert got[0] == pytest.approx(np.sqrt(np.mean(d_plain ** 2)), abs=0.002)
    assert got[3] == pytest.approx(np.sqrt(np.mean(d_wrist ** 2)), abs=0.0015)
    assert got[3] < 0.0015 and got[0] > got[3] + 0.0008   # the offsets taken out, to the field's error
    # a wrong object at the same pose: corrected too, but no shift within the prior makes it fit
    bad = np.asarray(fit(db45, wrong, *args, jnp.asarray(grasp)))
    assert bad[3] > 2 * got[3] and bad[3] > 0.003
    assert np.asarray(fit(db45, o, *args, None))[3] == np.inf
    both = jax.jit(jax.vmap(lambda db, o_: answer_fit(db, o_, *args, d_out, jnp.asarray(grasp), s_pt, s_w),
                            (None, 0)))(db45, jnp.asarray([o, wrong]))
    np.testing.assert_allclose(np.asarray(both), np.stack([got, bad]), rtol=1e-5, atol=1e-6)


def _hypotheses(db, rng, o, T):
    """Eight hypotheses around the truth of object o at T: the truth, 2 mm and 3 cm off, turned
    about the object's centre by 90° (near only for a symmetric object), two wrong objects at
    the true pose, and two invalid slots (log_w −inf)."""
    wrong = [db.index(n) for n in ("pitcher", "cuboid") if db.index(n) != o][:2]
    shift = lambda d: T @ np.block([[np.eye(3), np.asarray(d, float)[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
    c = np.asarray(db.fine_points)[o][np.asarray(db.fine_mask)[o]].mean(0)
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_rotvec([np.pi / 2, 0, 0]).as_matrix()
    turn[:3, 3] = c - turn[:3, :3] @ c
    poses = [T, shift([0.002, 0, 0]), shift([0, 0.03, 0]), T @ turn, T, T, T, T]
    objs = [o, o, o, o, *wrong, o, o]
    log_w = np.array([-0.5, -0.1, -0.2, -0.3, -0.05, -0.4, -np.inf, -np.inf], np.float32)
    return Hypotheses(jnp.asarray(objs, jnp.int32), jnp.asarray(np.stack(poses), jnp.float32), jnp.asarray(log_w))


def _near_np(db, h, o, T, tol, n=64):
    """NumPy: the mean distance of the true object's first n fine points, put at each hypothesis's
    pose, to the true surface at the true pose (cKDTree), below tol, for the true object only."""
    fm = np.asarray(db.fine_mask)[o]
    P = np.asarray(db.fine_points, np.float64)[o][fm][(np.arange(n) * fm.sum()) // n]
    tree = cKDTree(np.asarray(db.fine_points, np.float64)[o][fm] @ T[:3, :3].T + T[:3, 3])
    out = []
    for ob, Th in zip(np.asarray(h.obj), np.asarray(h.T_world_obj, np.float64)):
        out.append(ob == o and tree.query(P @ Th[:3, :3].T + Th[:3, 3])[0].mean() < tol)
    return np.array(out)


# one program each for both objects: the database, the true object and the pose are arguments
_near = jax.jit(lambda db, ob, Th, o, t: near_truth(db, ob, Th, o, t, 0.005))
_ranks_fn = lambda db, k, ob, hh, o, t: proposal_ranks(k, db, ob, PARAMS, hh, o, t, 0.005)
_ranks = jax.jit(_ranks_fn)
_ranks_runs = jax.jit(jax.vmap(_ranks_fn, in_axes=(None, None, None, 0, None, None)))


@pytest.mark.parametrize("name", ["mug", "sphere"])
def test_near_truth_and_proposal_ranks_match_numpy(db45, rng, name):
    o, T, obs = _case(db45, rng, name)
    h = _hypotheses(db45, rng, o, T)
    T = jnp.asarray(T, jnp.float32)
    near = np.asarray(_near(db45, h.obj, h.T_world_obj, jnp.int32(o), T))
    want = _near_np(db45, h, o, np.asarray(T, np.float64), 0.005)
    np.testing.assert_array_equal(near, want)
    assert near[0] and near[1] and not near[2] and not near[4] and not near[5]
    assert near[3] == (name == "sphere")                      # a turn about its centre: the same sphere

    key = jax.random.key(2)
    n_near, r_c, r_f = (int(x) for x in _ranks(db45, key, obs, h, jnp.int32(o), T))
    ok = np.isfinite(np.asarray(h.log_w))
    valid_near = want & ok
    assert n_near == valid_near.sum()
    rank = lambda w: min(int(np.sum(w > w[i])) for i in np.nonzero(valid_near)[0])
    assert r_c == rank(np.where(ok, np.asarray(h.log_w, np.float64), -np.inf))
    ref = ReferenceDB.from_database(db45)
    pc, mc = (np.asarray(a) for a in random_valid_subset(key, obs.contacts, obs.contact_mask, PARAMS.eval_contacts))
    full = np.array([sum(log_likelihood_np(ref, int(ob), Th, pc, mc, np.asarray(obs.free), np.asarray(obs.free_mask),
                                           PARAMS.d_outlier, PARAMS.d_thresh, PARAMS.lam)) if v else -np.inf
                     for ob, Th, v in zip(np.asarray(h.obj), np.asarray(h.T_world_obj, np.float64), ok)])
    assert r_f == rank(full)
    # vmap over runs equals single calls
    hs = jax.tree.map(lambda a: jnp.stack([a, a[::-1]]), h)
    batched = _ranks_runs(db45, key, obs, hs, jnp.int32(o), T)
    for b in range(2):
        one = _ranks(db45, key, obs, jax.tree.map(lambda a: a[b], hs), jnp.int32(o), T)
        assert [int(x[b]) for x in batched] == [int(x) for x in one]
    # no hypothesis near the truth: ranks −1
    far = h._replace(obj=jnp.full(8, (o + 1) % db45.n_objects, jnp.int32))
    assert [int(x) for x in _ranks(db45, key, obs, far, jnp.int32(o), T)] == [0, -1, -1]


def test_triplet_recall_matches_numpy(db45, rng):
    """The true rows of each triplet point (cKDTree of the true object's coarse points at the true
    pose), how many survive the pruning, and the feature rank of the best one (float64)."""
    o, T, obs = _case(db45, rng, "mug")
    p, key = PARAMS.ransac, jax.random.key(3)
    recall = jax.jit(lambda db, k, c, m, t: triplet_recall(k, db, c, m, p, o, t, 0.005))
    found, n_true, kept, rank = map(np.asarray, recall(db45, key, obs.contacts, obs.contact_mask,
                                                       jnp.asarray(T, jnp.float32)))
    t = propose_triplets(key, db45, obs.contacts, obs.contact_mask, p)
    np.testing.assert_array_equal(found, np.asarray(t.ok))
    P = np.asarray(t.points, np.float64)[np.asarray(t.idx)]                        # (N, 3, 3) world
    p_obj = (P - T[:3, 3]) @ T[:3, :3]
    feat_obj, feat_point = np.asarray(db45.feat_obj), np.asarray(db45.feat_point)
    own = np.flatnonzero(feat_obj == o)
    tree = cKDTree(np.asarray(db45.coarse_points, np.float64)[o][feat_point[own]])
    Fm = np.asarray(db45.feat_matrix, np.float64)
    feats = np.asarray(t.features.features, np.float64)[np.asarray(t.idx)]        # (N, 3, 33)
    rows = np.asarray(t.rows)
    for n in range(rows.shape[0]):
        for j in range(3):
            true_rows = own[tree.query_ball_point(p_obj[n, j], 0.005 - 1e-6)]
            assert abs(n_true[n, j] - len(true_rows)) <= 1                          # a float32 boundary
            assert abs(kept[n, j] - np.isin(rows[n, j], true_rows).sum()) <= 1
            if len(true_rows) == 0:
                assert rank[n, j] == -1
                continue
            d = ((Fm - feats[n, j]) ** 2).sum(1)
            want = int(np.sum(d < d[true_rows].min()))
            assert abs(rank[n, j] - want) <= max(2, 0.001 * want), (rank[n, j], want)
    assert (n_true > 0).mean() > 0.9                  # 1 mm noise, no EEF error: the truth is there
    assert (kept <= n_true).all() and (kept > 0).any()
