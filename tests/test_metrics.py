"""The experiment metrics against NumPy/SciPy oracles (cKDTree, scipy.stats)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import tactile_jax as tj
from tactile_jax.metrics import (POSE_ERROR_CAP, confusion_matrix, mean_ci, pose_error,
                                 pose_error_symmetric, pose_hit, rate_ci)


def _poses(rng, n, scale):
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(rng.normal(size=(n, 3)) * scale).as_matrix()
    T[:, :3, 3] = rng.normal(size=(n, 3)) * scale * 0.05
    return T.astype(np.float32)


def test_pose_errors_match_numpy_and_ckdtree_under_jit_and_vmap(db45, rng):
    n = 6
    objs = rng.integers(0, db45.n_objects, n).astype(np.int32)
    T_true = _poses(rng, n, 1.0)
    T_est = T_true @ _poses(rng, n, 0.05)                            # a few mm to cm off
    est = objs.copy()
    est[0] = (objs[0] + 1) % db45.n_objects                           # wrong object: undefined
    est[1] = -1                                                       # no answer: undefined
    T_est[2, :3, 3] += 0.5                                            # far off: capped at 4 cm
    f = jax.jit(jax.vmap(lambda db, *a: pose_error(db, *a), in_axes=(None, 0, 0, 0, 0)))
    g = jax.jit(jax.vmap(lambda db, *a: pose_error_symmetric(db, *a), in_axes=(None, 0, 0, 0, 0)))
    args = tuple(map(jnp.asarray, (objs, T_true, est, T_est)))
    e, v = map(np.asarray, f(db45, *args))
    es, vs = map(np.asarray, g(db45, *args))
    fine, fm = np.asarray(db45.fine_points, np.float64), np.asarray(db45.fine_mask)
    for i in range(n):
        P = fine[objs[i]][fm[objs[i]]]
        a = P @ T_true[i, :3, :3].T + T_true[i, :3, 3]
        b = P @ T_est[i, :3, :3].T + T_est[i, :3, 3]
        add = min(np.linalg.norm(a - b, axis=1).mean(), POSE_ERROR_CAP)
        adds = min(cKDTree(b).query(a)[0].mean(), POSE_ERROR_CAP)
        assert v[i] == vs[i] == (est[i] == objs[i])
        if v[i]:
            assert e[i] == pytest.approx(add, abs=2e-6)
            assert es[i] == pytest.approx(adds, abs=2e-6)
            assert es[i] <= e[i] + 1e-6                               # ADD-S never exceeds ADD
        else:
            assert e[i] == 0.0 and es[i] == 0.0
        single = pose_error(db45, *(jnp.asarray(x[i]) for x in (objs, T_true, est, T_est)))
        assert float(single[0]) == pytest.approx(float(e[i]), abs=1e-7)
    assert e[2] == pytest.approx(POSE_ERROR_CAP)
    assert np.isfinite(e).all() and np.isfinite(es).all()


def test_rate_ci_is_the_wilson_interval_of_scipy(rng):
    hits = rng.random((20, 7)) < np.linspace(0.0, 1.0, 7)             # runs × steps, 0 % … 100 %
    r = rate_ci(hits, axis=0)
    for s in range(7):
        k = int(hits[:, s].sum())
        ci = stats.binomtest(k, 20).proportion_ci(confidence_level=0.95, method="wilson")
        assert r.value[s] == pytest.approx(k / 20)
        assert r.lo[s] == pytest.approx(ci.low, abs=1e-9)
        assert r.hi[s] == pytest.approx(ci.high, abs=1e-9)
    empty = rate_ci(np.zeros((0, 3), bool))
    assert np.all(empty.value == 0) and np.all(empty.n == 0)


def test_mean_ci_is_the_student_t_interval_over_valid_entries(rng):
    x = rng.normal(0.01, 0.003, (15, 4))
    valid = rng.random((15, 4)) < 0.7
    valid[:, 3] = False
    valid[0, 3] = True                                                # one entry: no spread
    m = mean_ci(x, valid)
    for s in range(3):
        xs = x[valid[:, s], s]
        lo, hi = stats.t.interval(0.95, len(xs) - 1, loc=xs.mean(), scale=stats.sem(xs))
        assert m.value[s] == pytest.approx(xs.mean())
        assert m.lo[s] == pytest.approx(lo) and m.hi[s] == pytest.approx(hi)
    assert m.value[3] == m.lo[3] == m.hi[3] == pytest.approx(x[0, 3]) and m.n[3] == 1
    none = mean_ci(x, np.zeros_like(valid))
    assert np.all(none.value == 0) and np.all(np.isfinite(none.lo))


def test_mean_ci_clips_to_the_bounds_of_the_quantity():
    """Two explored fractions, 0.0 and 0.1: the t-interval (12.7 × half their spread) leaves
    [0, 1]; with bounds it is clipped, and the mean is unchanged."""
    x = np.array([[0.0], [0.1]])
    free = mean_ci(x)
    assert free.lo[0] < 0
    b = mean_ci(x, bounds=(0.0, 1.0))
    assert b.value[0] == pytest.approx(0.05)
    assert b.lo[0] == 0.0 and b.hi[0] == pytest.approx(free.hi[0])


def test_confusion_matrix_counts_and_bad_ids(rng):
    t = rng.integers(0, 5, 200)
    e = np.where(rng.random(200) < 0.1, -1, rng.integers(0, 5, 200))
    c = confusion_matrix(t, e, 5)
    want = np.zeros((5, 6), int)
    for a, b in zip(t, e):
        want[a, 5 if b < 0 else b] += 1
    np.testing.assert_array_equal(c, want)
    assert c.sum() == 200
    with pytest.raises(ValueError, match="recognised ids"):
        confusion_matrix([0], [7], 5)
    with pytest.raises(ValueError, match="true ids"):
        confusion_matrix([-1], [0], 5)


def test_symmetry_of_points_finds_a_three_fold_axis_and_none_in_a_blob(rng):
    from tactile_jax.metrics import symmetry_of_points
    # an irregular blob of points 2 mm apart on average: no rotation maps it onto itself
    blob = rng.normal(0, 1, (600, 3)) * np.array([0.05, 0.03, 0.02])
    blob = blob @ Rotation.from_rotvec(rng.normal(size=3)).as_matrix().T
    ok, R = symmetry_of_points(blob)
    assert not ok and np.allclose(R, np.eye(3))
    # the blob with its copies turned by 120° and 240° about an axis through its centroid
    base = np.abs(rng.normal(0, 1, (300, 3))) * np.array([0.04, 0.01, 0.03]) + np.array([0.02, 0, 0])
    axis = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    three = np.concatenate([base @ Rotation.from_rotvec([0, 0, a]).as_matrix().T for a in (0, 2 * np.pi / 3, 4 * np.pi / 3)])
    three = three @ axis.T + np.array([0.1, -0.2, 0.3])
    ok, R = symmetry_of_points(three)
    assert ok
    c = three.mean(0)
    moved = (three - c) @ R.T + c
    assert cKDTree(three).query(moved)[0].max() < 1e-6                # an exact symmetry
    angle = np.degrees(Rotation.from_matrix(R).magnitude())
    assert min(abs(angle - 120), abs(angle - 240)) < 1e-3, angle


def test_symmetric_objects_of_the_database(db45):
    from tactile_jax.metrics import symmetry_of_points
    fine, mask = np.asarray(db45.fine_points), np.asarray(db45.fine_mask)
    for name, want in (("sphere", True), ("cube_6cm", True), ("cylinder_r3_h12", True), ("nut", True),
                       ("mug", False), ("hammer", False), ("teapot", False)):
        o = db45.index(name)
        assert symmetry_of_points(fine[o][mask[o]])[0] == want, name


def test_pose_hit_uses_add_or_adds_by_symmetry(db45, rng):
    """A sphere turned about its centre: ADD is large, ADD-S about 0, so it is a hit only when
    the sphere counts as symmetric; a wrong object is never a hit; a 1 mm shift passes both."""
    o = db45.index("sphere")
    T = np.eye(4)
    T_rot = T.copy()
    T_rot[:3, :3] = Rotation.from_rotvec([0, 0, 1.0]).as_matrix()
    sym = pose_hit(db45, o, T, o, T_rot, symmetric=True)
    asym = pose_hit(db45, o, T, o, T_rot, symmetric=False)
    assert sym.hit and not asym.hit and sym.add == asym.add > 0.01 and sym.adds < 0.002
    P = np.asarray(db45.fine_points[o])[np.asarray(db45.fine_mask[o])]
    R = T_rot[:3, :3]
    assert sym.add == pytest.approx(np.linalg.norm(P - P @ R.T, axis=1).mean(), rel=1e-6)
    assert sym.adds == pytest.approx(cKDTree(P @ R.T).query(P)[0].mean(), rel=1e-6)
    T_shift = T.copy()
    T_shift[0, 3] = 0.001
    assert pose_hit(db45, o, T, o, T_shift, symmetric=False).hit
    wrong = pose_hit(db45, o, T, (o + 1) % db45.n_objects, T, symmetric=True)
    assert not wrong.hit and wrong.add == np.inf


def test_strided_adds_is_exact_on_its_sample_and_close_to_the_full_mean(db45, rng):
    """The experiments' ADD-S (1,024 query points, ``n_query``) on all 45 objects at poses a few
    mm and degrees off: equal to cKDTree over the same strided sample, and within four standard
    errors of a 1,024-point sample (or 0.02 mm) of the exact mean over every fine point. The
    bound is statistical, not a fixed share: the scanned fine points differ slightly between
    CPUs, and on one machine the bowl's sample was 4.0 % (2.1 standard errors) off where the
    largest on another was 2.7 %."""
    from tactile_jax.metrics import ADDS_QUERY_POINTS as Q
    n = db45.n_objects
    objs = np.arange(n, dtype=np.int32)
    T_true = _poses(rng, n, 1.0)
    T_est = T_true @ _poses(rng, n, 0.05)
    g = jax.jit(jax.vmap(lambda db, *a: pose_error_symmetric(db, *a, n_query=Q), in_axes=(None, 0, 0, 0, 0)))
    es, vs = map(np.asarray, g(db45, *map(jnp.asarray, (objs, T_true, objs, T_est))))
    fine, fm = np.asarray(db45.fine_points, np.float64), np.asarray(db45.fine_mask)
    rel = []
    for i in range(n):
        P = fine[i][fm[i]]
        a = P @ T_true[i, :3, :3].T + T_true[i, :3, 3]
        b = P @ T_est[i, :3, :3].T + T_est[i, :3, 3]
        d = cKDTree(b).query(a)[0]
        k = np.arange(Q)
        sample = d[k] if len(P) <= Q else d[(k * len(P)) // Q]
        assert vs[i] and es[i] == pytest.approx(min(sample.mean(), POSE_ERROR_CAP), abs=2e-6)
        exact = min(d.mean(), POSE_ERROR_CAP)
        se = d.std() / np.sqrt(min(Q, len(P)))          # of a random sample of that many points
        assert abs(es[i] - exact) <= max(4 * se, 2e-5), (db45.names[i], es[i], exact, se)
        rel.append(abs(es[i] - exact) / exact)
    assert max(rel) > 0                                   # the sample is a sample for the large ones


def test_explored_at_first_match_against_a_loop(rng):
    """The share explored at each run's first matched step, by a plain loop over runs and steps;
    a run that never matched has step 0 (the validity mask) and share 0, never NaN."""
    from tactile_jax.metrics import explored_at_first_match
    top5 = rng.random((40, 12)) < 0.15
    top5[3] = False
    explored = rng.random((40, 12))
    share, step = explored_at_first_match(top5, explored)
    for i in range(40):
        hits = [s for s in range(12) if top5[i, s]]
        assert step[i] == (hits[0] + 1 if hits else 0)
        assert share[i] == (explored[i, hits[0]] if hits else 0.0)
    assert step[3] == 0 and np.isfinite(share).all()
    with pytest.raises(ValueError, match=r"part_top5 \(40, 12\) and explored \(40, 11\)"):
        explored_at_first_match(top5, explored[:, :11])


def test_auroc_is_mann_whitney_u_and_counts_ties_and_inf(rng):
    """The open-set score's AUROC (issue 25) against scipy's Mann-Whitney U / (n_neg · n_pos),
    with ties (rounded scores) and answer-less steps (inf) on both sides."""
    from scipy.stats import mannwhitneyu
    neg = np.round(rng.normal(1.0, 0.5, 300), 1)
    pos = np.round(rng.normal(1.8, 0.7, 200), 1)
    neg[:5], pos[:9] = np.inf, np.inf
    u = mannwhitneyu(pos, neg, alternative="two-sided", method="asymptotic").statistic
    assert tj.auroc(neg, pos) == pytest.approx(u / (neg.size * pos.size), abs=1e-12)
    assert tj.auroc([0, 1], [2, 3]) == 1.0 and tj.auroc([2, 3], [0, 1]) == 0.0 and tj.auroc([1], [1]) == 0.5
    with pytest.raises(ValueError, match="both sides"):
        tj.auroc([], [1.0])
    with pytest.raises(ValueError, match="NaN"):
        tj.auroc([np.nan], [1.0])


def test_threshold_at_rate_calls_at_most_that_share_of_negatives_positive(rng):
    """The threshold chosen on known objects alone: at most max_rate of them lie above it, and
    no lower threshold keeps that (against a brute-force search over the scores)."""
    for n in (1, 7, 20, 101, 400):
        neg = rng.gamma(2.0, 1.0, n)
        if n > 20:
            neg[:3] = np.inf                         # answer-less steps are always "above"
        for rate in (0.0, 0.05, 0.2):
            tau = tj.threshold_at_rate(neg, rate)
            assert (neg > tau).mean() <= rate + 1e-12
            lower = [x for x in np.sort(neg) if x < tau]
            assert all((neg > x).mean() > rate for x in lower), (n, rate)
    assert tj.threshold_at_rate([1.0, np.inf], 0.0) == np.inf
    with pytest.raises(ValueError, match="max_rate"):
        tj.threshold_at_rate([1.0], 1.0)
