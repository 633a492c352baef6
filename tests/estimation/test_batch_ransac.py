"""Batch RANSAC (§4.3.2): components against NumPy oracles, and recognition on noise-free clouds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from scipy.stats import chisquare

from tactile_jax.estimation.batch_ransac import (RansacParams, batch_ransac, best, cloud_features, cloud_shortlist,
                                                 hashed_choice, prune, prune_objects, prune_per_object,
                                                 prune_shortlist, sample_triplet, smallest_k,
                                                 use_blocked_selection)
from tactile_jax.estimation.reference import cloud_features_np
from tactile_jax.objects.database import feature_blocks

from ..programs import RUN_BOUND
from .clouds import partial_view


def test_prune_is_exact_top_w(db45, rng):
    F = np.asarray(db45.feat_matrix)
    f = F[rng.integers(0, len(F))] + rng.normal(size=33).astype(np.float32)
    got = np.asarray(jax.jit(prune, static_argnums=2)(db45.feat_matrix, jnp.asarray(f), 300))
    want = np.argsort(((F - f) ** 2).sum(1))[:300]
    d = ((F - f) ** 2).sum(1)
    # same set up to ties at the boundary, in float32
    assert np.abs(np.sort(d[got]) - np.sort(d[want])).max() < 1e-2 * d[want].max()
    # rows of objects marked unknown (the open-set protocol) are never among the W
    row_ok = np.asarray(db45.without("mug", "pitcher").known)[np.asarray(db45.feat_obj)]
    got = np.asarray(jax.jit(prune, static_argnums=2)(db45.feat_matrix, jnp.asarray(f), 300, jnp.asarray(row_ok)))
    want = np.flatnonzero(row_ok)[np.argsort(d[row_ok])[:300]]
    assert row_ok[got].all()
    assert np.abs(np.sort(d[got]) - np.sort(d[want])).max() < 1e-2 * d[want].max()


def test_prune_per_object_keeps_each_objects_nearest_rows(db45, rng):
    F, m = np.asarray(db45.features), np.asarray(db45.coarse_mask)
    feat_obj, feat_point = np.asarray(db45.feat_obj), np.asarray(db45.feat_point)
    f = F[3, 10] + rng.normal(size=33).astype(np.float32)
    O, k = m.shape[0], 3000 // m.shape[0]
    db = db45.without("mug")
    rows, real = (np.asarray(a) for a in jax.jit(prune_per_object, static_argnums=2)(db, jnp.asarray(f), 3000))
    assert rows.shape == real.shape == (O * k,)
    # each slot's row is of its own object, at the coarse point the per-object top-k names
    np.testing.assert_array_equal(feat_obj[rows], np.repeat(np.arange(O), k))
    d = ((F - f) ** 2).sum(-1)
    d[~m] = np.inf
    for o in range(O):
        got = feat_point[rows[o * k:(o + 1) * k]]
        if db.names[o] == "mug":                               # unknown: no slot is a candidate
            assert not real[o * k:(o + 1) * k].any()
            continue
        assert real[o * k:(o + 1) * k].all()
        want = np.sort(d[o])[:k]
        # the same set up to float32 ties at the boundary
        assert np.abs(np.sort(d[o, got]) - want).max() < 1e-2 * want.max()


def test_feature_blocks_cut_each_objects_rows_without_straddling():
    """The block table against a hand count: rows 0-4 of object 0 (5), none of object 1, rows 5-12
    of object 2 (8), in blocks of 4."""
    rows, per_object = feature_blocks([5, 0, 8], block=4)
    np.testing.assert_array_equal(rows, [[0, 1, 2, 3], [4, -1, -1, -1], [5, 6, 7, 8], [9, 10, 11, 12]])
    np.testing.assert_array_equal(per_object, [[0, 1], [-1, -1], [2, 3]])


def test_the_block_table_is_derived_outside_jit_or_refused(db45):
    """A database rebuilt inside a traced function without its block table cannot derive it (its
    coarse mask is a tracer): a clear error, not a wrong table."""
    import dataclasses
    blocks = -(-np.asarray(db45.coarse_mask).sum(1) // 512)
    assert db45.feat_blocks.shape == (blocks.sum(), 512) and db45.object_blocks.shape == (45, blocks.max())
    with pytest.raises(ValueError, match="derived from a concrete coarse_mask"):
        jax.jit(lambda m: dataclasses.replace(db45, coarse_mask=m, feat_blocks=None).n_objects)(db45.coarse_mask)


def test_blocked_selection_by_default_follows_the_backend(monkeypatch):
    """``ransac.blocked_selection`` = None (the default) ranks in blocks on a GPU and per object
    on a CPU, the faster of the two on each (issue 25's measurements); a set flag wins."""
    assert RansacParams().blocked_selection is None
    for backend, want in (("cpu", False), ("gpu", True), ("tpu", True)):
        monkeypatch.setattr(jax, "default_backend", lambda b=backend: b)
        assert use_blocked_selection(None) is want
        assert use_blocked_selection(True) is True and use_blocked_selection(False) is False


@pytest.mark.parametrize("w", [3000, 450, 45 * 512])
def test_blocked_selection_equals_one_top_k_per_object(db45, rng, w):
    """The two-round selection over object-aligned blocks (``blocked_selection``) keeps, of every object, the rows of one
    ``top_k`` over its padded slots, nearest first, under jit and vmap, with an object marked
    unknown; at a quota of a whole block (w = 45 × 512) as well. Rows whose float32 distances
    tie to rounding may trade places: the ranking drops the constant |f|² (|x|² − 2 x·f, values
    of about 2·10⁴ for distances of about 10), so float32 resolves distances to about 10⁻⁶ of
    |x|² + |f|² (a few 10⁻³ near, more far), and the two programs' products round differently.
    The distances are compared in float64 to twice that resolution."""
    F = np.asarray(db45.feat_matrix, np.float64)
    f = (F[rng.integers(0, len(F), 6)] + 0.5 * rng.normal(size=(6, 33))).astype(np.float32)
    f[1] = F[7]                                                     # a row of object 0 (the pitcher)
    db = db45.without("mug")
    O, k = db.n_objects, w // db.n_objects
    sel = jax.jit(jax.vmap(prune_per_object, (None, 0, None, None)), static_argnums=(2, 3))
    got = [np.asarray(a) for a in sel(db, jnp.asarray(f), w, True)]
    want = [np.asarray(a) for a in sel(db, jnp.asarray(f), w, False)]
    np.testing.assert_array_equal(got[1], want[1])
    feat_obj = np.asarray(db.feat_obj)
    scale = (F ** 2).sum(1).max()
    for i in range(len(f)):
        d = ((F - f[i]) ** 2).sum(1)
        tol = 2e-6 * (scale + (f[i].astype(np.float64) ** 2).sum())
        rows, real = got[0][i].reshape(O, k), got[1][i].reshape(O, k)
        np.testing.assert_array_equal(feat_obj[rows], np.repeat(np.arange(O), k).reshape(O, k))
        dg, dw = np.where(real, d[rows], 0), np.where(real, d[want[0][i].reshape(O, k)], 0)
        np.testing.assert_allclose(np.sort(dg, 1), np.sort(dw, 1), atol=tol)
        assert (np.diff(dg, axis=1)[real[:, 1:]] >= -tol).all()      # nearest first
        if i == 1:                                                  # its own row first, at distance 0
            assert rows[feat_obj[7], 0] == 7
    rows, real = (np.asarray(a) for a in prune_per_object(db, jnp.asarray(f[2]), w, True))   # one call, unbatched
    d, tol = ((F - f[2]) ** 2).sum(1), 2e-6 * (scale + (f[2].astype(np.float64) ** 2).sum())
    np.testing.assert_array_equal(real, got[1][2])
    np.testing.assert_allclose(np.sort(np.where(real, d[rows], 0)), np.sort(np.where(real, d[got[0][2]], 0)), atol=tol)


def test_smallest_k_by_argmin_passes_equals_a_stable_sort(rng):
    """:func:`smallest_k` by argmin passes against NumPy's stable argsort (ties to the lower
    index, as ``top_k``'s): exactly the same indices and values, ascending, on rows with many
    ties, +inf, negative values and a signed zero, under jit and vmap; and equal to the
    ``top_k`` path it replaces."""
    d = rng.integers(-3, 4, size=(5, 7, 40)).astype(np.float32) * 0.5
    d[0, 0, :] = np.inf                                             # a row of +inf only
    d[1, :, ::3] = np.inf
    d[2, 0, 5], d[2, 0, 9] = -0.0, 0.0                              # −0 ties +0, as in top_k
    d[3] = rng.normal(size=(7, 40)).astype(np.float32)              # no ties
    for k in (1, 3, 4):
        want_i = np.argsort(d, -1, kind="stable")[..., :k]
        for quota in (k, 0):                                        # argmin passes, then top_k
            v, i = jax.jit(smallest_k, static_argnums=(1, 2))(jnp.asarray(d), k, quota)
            np.testing.assert_array_equal(np.asarray(i), want_i)
            np.testing.assert_array_equal(np.asarray(v), np.take_along_axis(d, want_i, -1))
        vm = jax.jit(jax.vmap(lambda x: smallest_k(x, k, k)))(jnp.asarray(d))
        np.testing.assert_array_equal(np.asarray(vm[1]), want_i)


@pytest.mark.parametrize("blocked", [True, False])
def test_a_small_quota_by_argmin_passes_keeps_the_same_rows(db45, rng, blocked):
    """At a quota of 3 rows per object (W = 135 of 45 objects, as W = 3,000 of 1,000 objects
    gives), the argmin passes (``ransac.argmin_quota``) select exactly the rows the sorts do, in
    blocks and over padded slots, with an object marked unknown, under jit and vmap."""
    F = np.asarray(db45.feat_matrix)
    f = (F[rng.integers(0, len(F), 4)] + 0.5 * rng.normal(size=(4, 33))).astype(np.float32)
    db = db45.without("mug")
    sel = jax.jit(jax.vmap(prune_per_object, (None, 0, None, None, None)), static_argnums=(2, 3, 4))
    got = [np.asarray(a) for a in sel(db, jnp.asarray(f), 135, blocked, 4)]
    want = [np.asarray(a) for a in sel(db, jnp.asarray(f), 135, blocked, 0)]
    assert got[0].shape == (4, 135)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert not got[1][:, 3 * db.index("mug"):3 * db.index("mug") + 3].any()


def test_prune_shortlist_keeps_the_quota_of_the_objects_nearest_to_the_triplet(db45, rng):
    """The M objects of least summed nearest feature distance (NumPy oracle), W // M rows each,
    per point; an unknown object is never shortlisted; M = O is the plain per-object prune."""
    F, m = np.asarray(db45.features), np.asarray(db45.coarse_mask)
    feat_obj, feat_point = np.asarray(db45.feat_obj), np.asarray(db45.feat_point)
    mug = db45.index("mug")
    f3 = (F[mug, [10, 50, 90]] + 0.3 * rng.normal(size=(3, 33))).astype(np.float32)
    d = ((F[None] - f3[:, None, None]) ** 2).sum(-1)                     # (3, O, Nc)
    d[:, ~m] = np.inf
    assert np.argmin(d.min(-1).sum(0)) == mug                           # the mug would lead the list
    db = db45.without("mug")
    M, k = 10, 3000 // 10
    rows, real = (np.asarray(a) for a in jax.jit(prune_shortlist, static_argnums=(2, 3))(db, jnp.asarray(f3), 3000, M))
    assert rows.shape == real.shape == (3, M * k) and real.all()
    d[:, mug] = np.inf
    want_objs = np.argsort(d.min(-1).sum(0), kind="stable")[:M]
    for i in range(3):
        for j, o in enumerate(want_objs):
            sl = rows[i, j * k:(j + 1) * k]
            np.testing.assert_array_equal(feat_obj[sl], o)
            want = np.sort(d[i, o])[:k]
            assert np.abs(np.sort(d[i, o, feat_point[sl]]) - want).max() < 1e-2 * want.max()
    full, _ = jax.jit(prune_shortlist, static_argnums=(2, 3))(db45, jnp.asarray(f3), 3000, 45)
    plain = np.stack([np.asarray(prune_per_object(db45, jnp.asarray(f), 3000)[0]) for f in f3])
    np.testing.assert_array_equal(np.sort(np.asarray(full), 1), np.sort(plain, 1))
    with pytest.raises(ValueError, match="prune_per_object=true as well"):
        RansacParams(object_shortlist=10)


def test_cloud_shortlist_ranks_objects_by_all_triplet_points(db45, rng):
    """``shortlist_scope="cloud"``: the M objects of least nearest feature distance summed over
    every point of the valid triplets (NumPy oracle; an invalid triplet counts for nothing), an
    unknown object never among them; under jit, and the triplets' rows are then those objects'
    quota (:func:`prune_objects`: its rows are of those objects only, all of them real)."""
    F, m = np.asarray(db45.features), np.asarray(db45.coarse_mask)
    mug, pitcher = db45.index("mug"), db45.index("pitcher")
    f = (F[mug, rng.integers(0, m[mug].sum(), (4, 3))] + 0.3 * rng.normal(size=(4, 3, 33))).astype(np.float32)
    f[3] = F[pitcher, :3]                                               # an invalid triplet: ignored
    tri_ok = np.array([True, True, True, False])
    near = np.empty((4, 3, F.shape[0]))                                 # (N, 3, O)
    for i, j in np.ndindex(4, 3):
        near[i, j] = np.where(m, ((F - f[i, j]) ** 2).sum(-1), np.inf).min(-1)
    score = near[tri_ok].sum((0, 1))
    M = 10
    got = np.asarray(jax.jit(cloud_shortlist, static_argnums=3)(db45, jnp.asarray(f), jnp.asarray(tri_ok), M))
    assert got[0] == mug
    assert set(got.tolist()) == set(np.argsort(score, kind="stable")[:M].tolist())
    db = db45.without("mug")
    got = np.asarray(jax.jit(cloud_shortlist, static_argnums=3)(db, jnp.asarray(f), jnp.asarray(tri_ok), M))
    score[mug] = np.inf
    assert mug not in got and set(got.tolist()) == set(np.argsort(score, kind="stable")[:M].tolist())
    rows, real = jax.jit(prune_objects, static_argnums=2)(db, jnp.asarray(f[0]), 3000, jnp.asarray(got))
    assert rows.shape == (3, M * (3000 // M)) and np.asarray(real).all()
    assert set(np.asarray(db.feat_obj)[np.asarray(rows)].ravel().tolist()) == set(got.tolist())
    with pytest.raises(ValueError, match="shortlist_scope"):
        RansacParams(prune_per_object=True, object_shortlist=10, shortlist_scope="object")


def test_hashed_choice_is_uniform_over_the_true_entries(rng):
    mask = np.zeros(3000, bool)
    mask[rng.choice(3000, 37, replace=False)] = True
    seeds = jnp.asarray(rng.integers(0, 2**32, 37 * 400, dtype=np.uint64).astype(np.uint32))
    got = np.asarray(jax.jit(jax.vmap(hashed_choice, (0, None)))(seeds, jnp.asarray(mask)))
    assert mask[got].all()
    counts = np.bincount(got, minlength=3000)[mask]
    assert chisquare(counts).pvalue > 1e-3, counts
    # consecutive seeds (as from a counter) are as good
    got = np.asarray(jax.vmap(hashed_choice, (0, None))(jnp.arange(37 * 400, dtype=jnp.uint32), jnp.asarray(mask)))
    assert chisquare(np.bincount(got, minlength=3000)[mask]).pvalue > 1e-3
    assert int(hashed_choice(jnp.uint32(5), jnp.zeros(3000, bool))) == 0


def test_triplets_respect_spacing_and_mask(rng):
    pts = jnp.asarray(rng.uniform(-0.05, 0.05, (500, 3)), jnp.float32)
    ok = jnp.asarray(rng.random(500) < 0.5)
    idx, found = jax.jit(jax.vmap(lambda k: sample_triplet(k, pts, ok, 0.03)))(jax.random.split(jax.random.key(0), 200))
    idx, found = np.asarray(idx), np.asarray(found)
    assert found.all()
    P = np.asarray(pts)
    for i in idx:
        assert np.asarray(ok)[i].all()
        assert min(np.linalg.norm(P[i[0]] - P[i[1]]), np.linalg.norm(P[i[0]] - P[i[2]]),
                   np.linalg.norm(P[i[1]] - P[i[2]])) >= 0.03 - 1e-6
    _, none = sample_triplet(jax.random.key(1), pts, jnp.zeros(500, bool), 0.03)
    assert not bool(none)


@pytest.mark.slow      # an acceptance check, run-bound (53 s of make test's 15 minutes): make test-slow
def test_batch_ransac_recognises_noise_free_partial_clouds(db45, rng):
    """≥ 30 % of the surface, noise free: the best hypothesis is the right object at ADD < 5 mm,
    or ADD-S < 5 mm for an object with a rotational symmetry (a CPU-sized version of the
    acceptance: 15 objects, case b)."""
    from tactile_jax.metrics import pose_hit, symmetry_of_points
    M = 2048
    params = RansacParams(n_triplets=50, n_registrations=200)
    objs = list(range(0, db45.n_objects, 3))
    clouds, masks, T_true = [], [], []
    for o in objs:
        c, m, T, _, _ = partial_view(db45, o, rng, 0.6, M)                 # 40 % of the points
        clouds.append(c), masks.append(m), T_true.append(T)
    run = jax.jit(lambda db, ks, cs, ms: jax.lax.map(lambda a: best(batch_ransac(a[0], db, a[1], a[2], params)),
                                                     (ks, cs, ms)), compiler_options=RUN_BOUND)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(2), i))(jnp.arange(len(objs)))
    o_est, T_est, _ = map(np.asarray, run(db45, keys, jnp.asarray(np.stack(clouds)), jnp.asarray(np.stack(masks))))
    fine, fmask = np.asarray(db45.fine_points), np.asarray(db45.fine_mask)
    hits = [pose_hit(db45, o, T_true[i], int(o_est[i]), T_est[i], symmetry_of_points(fine[o][fmask[o]])[0]).hit
            for i, o in enumerate(objs)]
    print(f"\nBatch RANSAC (N=50, R=200) on {len(objs)} noise-free partial clouds: {np.mean(hits):.2f}")
    assert np.mean(hits) >= 0.8


def test_collinear_points_give_no_triplet(rng):
    line = jnp.asarray(np.linspace(0, 0.1, 200)[:, None] * np.array([1.0, 0.3, -0.2]), jnp.float32)
    _, found = jax.vmap(lambda k: sample_triplet(k, line, jnp.ones(200, bool), 0.02))(
        jax.random.split(jax.random.key(0), 50))
    assert not np.asarray(found).any()


def test_geometric_registration_hits_the_truth_as_often_as_counting_says(db45, rng):
    """register_geometric against a brute-force NumPy count: registration i fixes triplet point
    j = i mod 3 to one of its W rows, then draws each partner uniformly among the object's coarse
    points at the cloud's distances. With the true row among W = 4 rows of point j, the chance
    that a registration lands on the true triplet exactly is 1/W · 1/|B| · 1/|C|, where B (the
    points at d(j, j+1) from the true point) and C (those at both distances from it and from the
    true partner of j+1) are counted here from the database's arrays; the hits must match the sum
    of those chances. A point without a candidate row (``rows_ok`` false) registers nothing, and
    the kernel vmapped over triplets equals single calls."""
    from tactile_jax.estimation.batch_ransac import register_geometric
    o, tol = db45.index("pitcher"), 0.0005
    feat_obj, feat_point = np.asarray(db45.feat_obj), np.asarray(db45.feat_point)
    Q = np.asarray(db45.coarse_points[o], np.float64)
    M = np.asarray(db45.coarse_mask[o])
    own = np.flatnonzero(feat_obj == o)
    while True:                                     # three rows of the pitcher, 3 cm apart
        tri = rng.choice(own, 3, replace=False)
        q = Q[feat_point[tri]]
        if min(np.linalg.norm(q[i] - q[(i + 1) % 3]) for i in range(3)) > 0.03:
            break
    R_, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R_ *= np.sign(np.linalg.det(R_))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_, rng.normal(size=3) * 0.1
    p_world = q @ R_.T + T[:3, 3]
    others = rng.choice(np.flatnonzero(feat_obj != o), (3, 3))
    rows = np.concatenate([tri[:, None], others], 1)                        # the true row first
    expected = []
    for j in range(3):
        a, b, c = (j + np.arange(3)) % 3
        B = M & (np.abs(np.linalg.norm(Q - q[a], axis=1) - np.linalg.norm(q[a] - q[b])) < tol)
        C = M & (np.abs(np.linalg.norm(Q - q[a], axis=1) - np.linalg.norm(q[a] - q[c])) < tol) \
            & (np.abs(np.linalg.norm(Q - q[b], axis=1) - np.linalg.norm(q[b] - q[c])) < tol)
        expected.append(1 / 4 / B.sum() / C.sum())
    n = 3 * 6000
    f = jax.jit(register_geometric, static_argnums=4)
    obj, T_est, ok = map(np.asarray, f(jax.random.key(3), db45, jnp.asarray(rows, jnp.int32),
                                       jnp.asarray(p_world, jnp.float32), n, tol))
    assert (obj[ok] == o).sum() > 0 and np.isin(obj, np.concatenate([[o], feat_obj[others].ravel()])).all()
    err = np.linalg.norm(np.einsum("nij,kj->nki", T_est[:, :3, :3], q) + T_est[:, None, :3, 3] - p_world, axis=2)
    hit = ok & (obj == o) & (err.max(1) < 1e-4)
    for j in range(3):
        mean = expected[j] * n / 3
        got = hit[j::3].sum()
        assert abs(got - mean) < 4 * np.sqrt(mean) + 1, (j, got, mean)
    # no candidate for point 0: its registrations (i mod 3 = 0) are invalid, the others are not
    rows_ok = jnp.ones((3, 4), bool).at[0].set(False)
    ok0 = np.asarray(f(
        jax.random.key(4), db45, jnp.asarray(rows, jnp.int32), jnp.asarray(p_world, jnp.float32), 300, 0.003, rows_ok)[2])
    assert not ok0[0::3].any() and ok0[1::3].any() and ok0[2::3].any()
    # more geometric registrations than registrations is refused, naming the field and the bound
    with pytest.raises(ValueError, match=r"ransac\.geometric_registrations: .*n_registrations \(10\).*−1"):
        RansacParams(n_registrations=10, geometric_registrations=11)
    assert RansacParams(n_registrations=10, geometric_registrations=-1).geometric_registrations == -1
    # vmapped over triplets (as batch_ransac runs it) equals single calls
    keys = jax.random.split(jax.random.key(5), 2)
    R2 = jnp.stack([jnp.asarray(rows, jnp.int32)] * 2)
    P2 = jnp.stack([jnp.asarray(p_world, jnp.float32), jnp.asarray(p_world + 0.01, jnp.float32)])
    vm = jax.jit(jax.vmap(lambda k, r, p_, d: register_geometric(k, d, r, p_, 60, 0.003), (0, 0, 0, None)))(keys, R2, P2, db45)
    for i in range(2):
        single = f(keys[i], db45, R2[i], P2[i], 60, 0.003)
        for a_, b_ in zip(vm, single):
            np.testing.assert_allclose(np.asarray(a_[i]), np.asarray(b_), atol=1e-5)


def test_triplets_within_one_grasp_where_it_has_the_points(rng):
    """With grasp ids a triplet's second and third points share the first one's grasp whenever
    that grasp holds points far enough apart, and come from any grasp when it does not; without,
    the draw is the plain one (the same indices for the same key). Batch RANSAC refuses the
    option on a cloud without grasp ids, naming the field."""
    a = rng.uniform(-0.05, 0.05, (200, 3))
    b = rng.uniform(-0.05, 0.05, (200, 3)) + [0.3, 0.0, 0.0]
    lone = rng.uniform(-0.004, 0.004, (20, 3)) + [0.0, 0.4, 0.0]   # grasp 2: no two points 3 cm apart
    pts = jnp.asarray(np.concatenate([a, b, lone]), jnp.float32)
    grasp = jnp.asarray(np.r_[np.zeros(200), np.ones(200), np.full(20, 2)].astype(np.int32))
    ok = jnp.ones(420, bool)
    keys = jax.random.split(jax.random.key(3), 300)
    f = jax.jit(jax.vmap(lambda k, g: sample_triplet(k, pts, ok, 0.03, g), in_axes=(0, None)))
    idx, found = map(np.asarray, f(keys, grasp))
    G = np.asarray(grasp)
    assert found.all()
    first_own = G[idx[:, 0]] < 2
    assert (G[idx[first_own]] == G[idx[first_own, :1]]).all()          # one grasp each
    assert set(G[idx[first_own, 0]]) == {0, 1}
    assert (~first_own).any() and (G[idx[~first_own, 1:]] < 2).all()  # the lone point's partners
    P = np.asarray(pts)
    for i in idx:
        assert min(np.linalg.norm(P[i[0]] - P[i[1]]), np.linalg.norm(P[i[0]] - P[i[2]]),
                   np.linalg.norm(P[i[1]] - P[i[2]])) >= 0.03 - 1e-6
    plain = jax.jit(jax.vmap(lambda k: sample_triplet(k, pts, ok, 0.03)))(keys)[0]
    assert not np.array_equal(np.asarray(plain), idx)                  # the plain draw mixes grasps
    assert (G[np.asarray(plain)[:, 0]] != G[np.asarray(plain)[:, 1]]).any()
    with pytest.raises(ValueError, match=r"ransac\.triplets_within_grasp: the cloud carries no grasp ids"):
        batch_ransac(jax.random.key(0), None, pts, ok, RansacParams(triplets_within_grasp=True))


def test_features_within_grasp_see_only_their_own_grasps_patch():
    """Two grasps' patches of one sphere cap, the second the first reflected through its centroid
    (so the whole cloud, each patch and the oracle orient normals from one centroid), crossing
    each other: with the grasp ids each point's normal, FPFH and interior flag are those of its
    own patch alone (the same kernel with the other patch masked out, to float rounding, and the
    NumPy oracle of that patch); without them the patches' crossing corrupts both."""
    params = RansacParams()
    u, v = np.meshgrid(np.arange(-7, 8), np.arange(-7, 8))
    xy = np.stack([u.ravel(), v.ravel()], 1) * 0.0035                    # ≈ 26 neighbours in 1 cm
    xy = xy[np.linalg.norm(xy, axis=1) < 0.025]
    A = np.c_[xy, np.sqrt(0.05 ** 2 - (xy ** 2).sum(1))]                 # a cap of a 5 cm sphere
    B = 2 * A.mean(0) - A
    pts = np.concatenate([A, B, np.zeros((6, 3))]).astype(np.float32)
    nA = len(A)
    grasp = np.r_[np.zeros(nA), np.ones(nA), -np.ones(6)].astype(np.int32)
    mask = grasp >= 0
    f = jax.jit(lambda p_, m_, g_: cloud_features(p_, m_, params, g_))
    grouped = f(jnp.asarray(pts), jnp.asarray(mask), jnp.asarray(grasp))
    plain = jax.jit(lambda p_, m_: cloud_features(p_, m_, params))(jnp.asarray(pts), jnp.asarray(mask))
    for g, sl in ((0, slice(0, nA)), (1, slice(nA, 2 * nA))):
        alone = jax.jit(lambda p_, m_: cloud_features(p_, m_, params))(jnp.asarray(pts), jnp.asarray(mask & (grasp == g)))
        for got, want in zip(grouped, alone):
            np.testing.assert_allclose(np.asarray(got)[sl], np.asarray(want)[sl], atol=1e-4)
        n_np, f_np, in_np = cloud_features_np(pts[sl], params)
        assert np.sum(np.asarray(grouped.normals)[sl] * n_np, 1).min() > 0.999
        fj = np.asarray(grouped.features)[sl]
        cos = np.sum(fj * f_np, 1) / np.maximum(np.linalg.norm(fj, axis=1) * np.linalg.norm(f_np, axis=1), 1e-12)
        assert np.median(cos) > 0.99
        assert (np.asarray(grouped.interior)[sl] == in_np).mean() > 0.95
    # without the grasp ids the crossing patches mix: some normals turn, many features change
    cos_n = np.abs(np.sum(np.asarray(plain.normals)[:2 * nA] * np.asarray(grouped.normals)[:2 * nA], 1))
    assert np.percentile(cos_n, 10) < 0.99
    # the grasp ids are needed where asked for
    with pytest.raises(ValueError, match="features_within_grasp"):
        batch_ransac(jax.random.key(0), None, jnp.asarray(pts), jnp.asarray(mask),
                     RansacParams(features_within_grasp=True))


def test_focused_registrations_start_from_the_held_objects(db45, rng):
    """``focus_share`` s of the registrations draw their first row among the rows of the objects
    the ``focus`` mask holds, the rest among all candidates: with k of W rows of the held object
    o, a share s + (1 − s)·k/W of the registrations is of o (binomial, 4σ), for the geometric and
    the paper's registration alike; s = 0, and a mask that holds none of the rows' objects, give
    exactly the search without a mask; the mask follows the candidates (``rows_ok``), and a focus
    without them, or a share without the per-object prune or outside [0, 1], is refused by
    name; vmapped equals single calls."""
    from tactile_jax.estimation.batch_ransac import register_geometric, register_triplet
    feat_obj = np.asarray(db45.feat_obj)
    o = db45.index("mug")
    W, k = 12, 3
    own, rest = np.flatnonzero(feat_obj == o), np.flatnonzero(feat_obj != o)
    rows = np.stack([np.concatenate([rng.choice(own, k, replace=False), rng.choice(rest, W - k, replace=False)])
                     for _ in range(3)])
    rows = jnp.asarray(rows, jnp.int32)
    p_world = jnp.asarray(rng.normal(size=(3, 3)) * 0.03, jnp.float32)
    focus = jnp.zeros(db45.n_objects, bool).at[o].set(True)
    n = 3 * 1000
    geo = jax.jit(lambda key, f, s, ok: register_geometric(key, db45, rows, p_world, n, 0.003, ok, f, s))
    all_ok = jnp.ones((3, W), bool)
    pap = jax.jit(lambda key, f, s: register_triplet(key, db45, rows, p_world, n, 0.003, all_ok, 0, f, s))
    key = jax.random.key(7)
    for s in (1.0, 0.5):
        for out in (geo(key, focus, s, all_ok), pap(key, focus, s)):
            got = int((np.asarray(out[0]) == o).sum())
            p = s + (1 - s) * k / W
            assert abs(got - p * n) < 4 * np.sqrt(n * p * (1 - p)) + 1, (s, got, p * n)
    # share 0, or a mask naming no row's object: the unmasked search, draw for draw
    none_held = jnp.zeros(db45.n_objects, bool).at[np.setdiff1d(np.arange(db45.n_objects),
                                                                  feat_obj[np.asarray(rows)].ravel())[0]].set(True)
    plain_geo = jax.jit(lambda key: register_geometric(key, db45, rows, p_world, n, 0.003, all_ok))(key)
    plain_pap = jax.jit(lambda key: register_triplet(key, db45, rows, p_world, n, 0.003, all_ok))(key)
    for f, s in ((focus, 0.0), (none_held, 1.0)):
        for a_, b_ in zip(geo(key, f, s, all_ok), plain_geo):
            np.testing.assert_array_equal(np.asarray(a_), np.asarray(b_))
        for a_, b_ in zip(pap(key, f, s), plain_pap):
            np.testing.assert_array_equal(np.asarray(a_), np.asarray(b_))
    # the held object's rows that are not candidates are never drawn: with none of them left,
    # every registration draws among all the candidates
    no_own = all_ok.at[:, :k].set(False)
    assert not (np.asarray(geo(key, focus, 1.0, no_own)[0]) == o).any()
    # vmapped over keys equals single calls
    one = lambda kk: register_geometric(kk, db45, rows, p_world, 30, 0.003, all_ok, focus, 0.5)
    keys = jax.random.split(jax.random.key(8), 2)
    vm = jax.jit(jax.vmap(one))(keys)
    for i in range(2):
        for a_, b_ in zip(vm, jax.jit(one)(keys[i])):
            np.testing.assert_allclose(np.asarray(a_[i]), np.asarray(b_), atol=1e-5)
    with pytest.raises(ValueError, match=r"ransac\.focus_share"):
        RansacParams(focus_share=1.5, prune_per_object=True)
    # the focus draws among the per-object prune's candidates: without them it is refused
    with pytest.raises(ValueError, match=r"ransac\.focus_share: .*prune_per_object=true"):
        RansacParams(focus_share=0.5)
    with pytest.raises(ValueError, match="rows_ok"):
        register_triplet(key, db45, rows, p_world, 3, 0.003, None, 0, focus, 0.5)
