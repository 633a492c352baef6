"""Batch RANSAC (§4.3.2): components against NumPy oracles, and recognition on noise-free clouds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from scipy.stats import chisquare

from tactile_jax.estimation.batch_ransac import (RansacParams, batch_ransac, best, hashed_choice, prune,
                                                 prune_per_object, prune_shortlist, sample_triplet)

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
