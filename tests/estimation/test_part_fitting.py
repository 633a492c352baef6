"""Part fitting (Algorithms 2-3, eq. 11-12) and part match evaluation (§5.3), against NumPy/SciPy."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import jax
import jax.numpy as jnp

from tactile_jax.estimation.part_fitting import (PartFittingParams, PartMatches, best_hypothesis,
                                                 calculate_weight, check_part_placement, overlap_fraction,
                                                 part_fitting, top_distinct_parts, top_matches)

SMALL = PartFittingParams(n_init=20, t_matches=6, n_rounds=8, q_tries=10, k_tries=20)


def _pose(rng, scale=0.05):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.normal(size=3) * scale
    return T


def _scene(seed):
    """Object 0 with parts 0-2, object 1 with parts 3-4; regions 0-2 see object 0's parts 0-2 at
    its true pose (weight 0.5 each) among distractor matches of object 1; region 3 is empty."""
    rng = np.random.default_rng(seed)
    part_object = np.array([0, 0, 0, 1, 1], np.int32)
    T_obj_part = np.stack([_pose(rng) for _ in range(5)])
    T_world_obj = _pose(rng, 0.2)
    G, t = 4, SMALL.t_matches
    part = np.full((G, t), -1, np.int32)
    Tm = np.tile(np.eye(4), (G, t, 1, 1))
    w = np.zeros((G, t))
    for r in range(3):
        part[r, 0] = r
        noise = np.eye(4)
        noise[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * 0.01).as_matrix()
        noise[:3, 3] = rng.normal(size=3) * 0.001
        Tm[r, 0] = T_world_obj @ T_obj_part[r] @ noise
        w[r, 0] = 0.5
        for i in range(1, t):
            part[r, i] = rng.integers(3, 5)
            Tm[r, i] = _pose(rng, 0.2)
            w[r, i] = 0.5 / (t - 1)
    m = PartMatches(jnp.asarray(part), jnp.asarray(Tm, jnp.float32), jnp.asarray(w, jnp.float32),
                    jnp.asarray([120, 60, 90, 0]), jnp.asarray([True, True, True, False]))
    return m, jnp.asarray(part_object), jnp.asarray(T_obj_part, jnp.float32), T_world_obj, T_obj_part


def _weight_numpy(member, match, m, T_world_obj, T_obj_part, params, founder):
    """Eq. 11 with the closeness form of eq. 12, in float64 with SciPy rotation vectors."""
    pts = np.asarray(m.n_points, float)
    ratio = pts / pts[np.asarray(m.valid)].max()
    th = np.array([params.thresh_pos] * 3 + [params.thresh_rot] * 3)
    total = 0.0
    for r in np.nonzero(member)[0]:
        i = match[r]
        if r == founder:
            err = 1.0
        else:
            D = np.linalg.inv(T_world_obj @ T_obj_part[int(m.part[r, i])]) @ np.asarray(m.T_world_part[r, i], float)
            delta = np.abs(np.r_[D[:3, 3], Rotation.from_matrix(D[:3, :3]).as_rotvec()])
            err = np.prod(1 - delta / th)
        total += float(m.weight[r, i]) * ratio[r] * err
    return total


def test_check_part_placement_against_numpy():
    rng = np.random.default_rng(3)
    p = PartFittingParams()
    for _ in range(20):
        T_wo, T_op = _pose(rng, 0.2), _pose(rng)
        d = np.eye(4)
        rv = rng.normal(size=3) * rng.choice([0.02, 0.4])
        d[:3, :3] = Rotation.from_rotvec(rv).as_matrix()
        d[:3, 3] = rng.normal(size=3) * rng.choice([0.002, 0.05])
        T_wp = T_wo @ T_op @ d
        ok, err = jax.jit(lambda a, b, c: check_part_placement(a, b, c, p))(
            *(jnp.asarray(x, jnp.float32) for x in (T_wo, T_op, T_wp)))
        delta = np.abs(np.r_[d[:3, 3], rv]) / np.array([p.thresh_pos] * 3 + [p.thresh_rot] * 3)
        assert bool(ok) == bool((delta < 1).all())
        np.testing.assert_allclose(float(err), np.prod(1 - delta) if (delta < 1).all() else 0.0, atol=2e-3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_part_fitting_finds_the_object_with_all_regions(seed):
    m, po, Top, T_true, Top_np = _scene(seed)
    h = jax.jit(lambda k: part_fitting(k, m, po, Top, SMALL))(jax.random.key(seed))
    obj, T, w, member = best_hypothesis(h)
    assert int(obj) == 0
    np.testing.assert_array_equal(np.asarray(member), [True, True, True, False])
    # the pose comes from one of the correct matches: within their noise of the truth
    assert np.linalg.norm(np.asarray(T)[:3, 3] - T_true[:3, 3]) < 0.01
    R_err = Rotation.from_matrix(np.asarray(T, float)[:3, :3].T @ T_true[:3, :3]).magnitude()
    assert R_err < np.radians(5)
    # every stored weight is eq. 11 of its own members (oracle in float64)
    i = int(np.argmax(np.where(np.asarray(h.obj) >= 0, np.asarray(h.weight), -1)))
    founder = int(np.nonzero(np.isclose(np.asarray(h.error[i]), 1.0) & np.asarray(h.member[i]))[0][0])
    ref = _weight_numpy(np.asarray(h.member[i]), np.asarray(h.match[i]), m, np.asarray(h.T_world_obj[i], float),
                        Top_np, SMALL, founder)
    np.testing.assert_allclose(float(w), ref, rtol=1e-3)
    np.testing.assert_allclose(float(calculate_weight(h.member[i], h.match[i], h.error[i], m)), float(w), rtol=1e-6)
    assert np.isfinite(np.asarray(h.weight)).all()


def test_part_fitting_vmap_equals_single_runs():
    m, po, Top, _, _ = _scene(0)
    keys = jnp.stack([jax.random.key(5), jax.random.key(6)])
    f = lambda k: part_fitting(k, m, po, Top, SMALL)
    hb = jax.jit(jax.vmap(f))(keys)
    for b in range(2):
        hs = jax.jit(f)(keys[b])
        np.testing.assert_array_equal(np.asarray(hb.obj[b]), np.asarray(hs.obj))
        np.testing.assert_allclose(np.asarray(hb.weight[b]), np.asarray(hs.weight), rtol=1e-5, atol=1e-7)


def test_no_valid_region_gives_no_hypothesis():
    m, po, Top, _, _ = _scene(0)
    m = m._replace(valid=jnp.zeros(4, bool), weight=jnp.zeros_like(m.weight))
    h = part_fitting(jax.random.key(0), m, po, Top, SMALL)
    obj, T, w, member = best_hypothesis(h)
    assert int(obj) == -1 and not bool(member.any()) and np.isfinite(np.asarray(T)).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_top_distinct_parts_rank_parts_not_particles(seed):
    """Particles cluster on few parts: the ranking keeps each part once, at its best particle,
    against a NumPy oracle; fewer live parts than k leave −1; vmap equals single calls."""
    rng = np.random.default_rng(seed)
    n, k = 40, 5
    part = rng.integers(0, 4 + seed, n).astype(np.int32)
    score = rng.normal(size=n).astype(np.float32)
    score[rng.random(n) < 0.2] = -np.inf                          # dead particles
    T = np.tile(np.eye(4, dtype=np.float32), (n, 1, 1))
    T[:, 0, 3] = np.arange(n)                                     # tells the particles apart
    f = jax.jit(lambda p_, T_, s_: top_distinct_parts(p_, T_, s_, k, 4 + seed))
    got_p, got_T = map(np.asarray, f(jnp.asarray(part), jnp.asarray(T), jnp.asarray(score)))
    best = {}
    for j in np.argsort(-score, kind="stable"):
        if np.isfinite(score[j]) and part[j] not in best:
            best[part[j]] = j
    want = sorted(best.items(), key=lambda kv: -score[kv[1]])[:k]
    assert got_p.tolist() == [p_ for p_, _ in want] + [-1] * (k - len(want))
    np.testing.assert_array_equal(got_T[:len(want), 0, 3], [j for _, j in want])
    assert len(set(got_p[got_p >= 0].tolist())) == (got_p >= 0).sum()
    # batched over regions
    P = jnp.asarray(np.stack([part, part[::-1]]))
    S = jnp.asarray(np.stack([score, score[::-1]]))
    TT = jnp.asarray(np.stack([T, T[::-1]]))
    bp, _ = jax.vmap(lambda p_, T_, s_: top_distinct_parts(p_, T_, s_, k, 4 + seed))(P, TT, S)
    np.testing.assert_array_equal(np.asarray(bp[0]), got_p)
    np.testing.assert_array_equal(np.asarray(bp[1]), np.asarray(f(P[1], TT[1], S[1])[0]))


def test_top_matches_and_overlap_fraction():
    rng = np.random.default_rng(0)
    score = jnp.asarray(np.r_[rng.normal(size=8), [-np.inf, -np.inf]], jnp.float32)
    part = jnp.arange(10, dtype=jnp.int32)
    T = jnp.tile(jnp.eye(4), (10, 1, 1))
    p, _, w = top_matches(part, T, score, 4)
    order = np.argsort(-np.asarray(score))[:4]
    np.testing.assert_array_equal(np.asarray(p), order)
    e = np.exp(np.asarray(score)[order] - np.asarray(score)[order].max())
    np.testing.assert_allclose(np.asarray(w), e / e.sum(), rtol=1e-5)
    # a temperature: weights ∝ exp(score / τ), same order; a sharp one puts the weight on the best
    for tau in (0.5, 1e-3):
        p2, _, w2 = jax.jit(lambda s_: top_matches(part, T, s_, 4, tau))(score)
        np.testing.assert_array_equal(np.asarray(p2), order)
        e2 = np.exp((np.asarray(score, np.float64)[order] - np.asarray(score)[order].max()) / tau)
        np.testing.assert_allclose(np.asarray(w2), e2 / e2.sum(), rtol=1e-4, atol=1e-7)
    with pytest.raises(ValueError, match="match_temperature"):
        top_matches(part, T, score, 4, 0.0)
    # overlap: part points with a region point within 5 mm, against a cKDTree count
    pts = rng.uniform(-0.05, 0.05, size=(300, 3))
    region = pts[:120] + rng.normal(size=(120, 3)) * 0.002
    Tp = _pose(rng)
    region_w = region @ Tp[:3, :3].T + Tp[:3, 3]
    got = overlap_fraction(jnp.asarray(pts, jnp.float32), jnp.ones(300, bool), jnp.asarray(Tp, jnp.float32),
                           jnp.asarray(region_w, jnp.float32), jnp.ones(120, bool), 0.005)
    d, _ = cKDTree(region).query(pts)
    np.testing.assert_allclose(float(got), np.mean(d < 0.005), atol=1 / 300)


def test_region_recognised_needs_overlap_and_fit_quality():
    """Part match evaluation (§5.3): overlap ≥ 0.3 and eq. 7 (a mean over points) above the quality
    index; the default index is the weight of points 5 mm from the part (eq. 5, d_outlier 20 cm)."""
    from tactile_jax.estimation.likelihood import contact_error
    from tactile_jax.estimation.part_fitting import PartFittingParams, region_recognised
    p = PartFittingParams()
    np.testing.assert_allclose(-float(contact_error(jnp.float32(0.005), 0.2)), p.quality_index, rtol=1e-5)
    good, poor = -float(contact_error(jnp.float32(0.002), 0.2)), -float(contact_error(jnp.float32(0.01), 0.2))
    ov = jnp.array([0.5, 0.5, 0.2, 0.2])
    lw = jnp.array([good, poor, good, poor])
    got = jax.jit(lambda o, w: region_recognised(o, w, p))(ov, lw)
    np.testing.assert_array_equal(np.asarray(got), [True, False, False, False])


def test_match_prior_against_hand_counts():
    """π = 1 / (n_classes(obj) · |class|): object 0 has classes {0, 1} and {2}, object 1 has
    {3, 4, 5}, {6} and {7}; without classes π = 1 / n_parts(obj). π sums to 1 over each object."""
    from tactile_jax.estimation.part_fitting import match_prior
    po = jnp.asarray([0, 0, 0, 1, 1, 1, 1, 1], jnp.int32)
    pc = jnp.asarray([0, 0, 2, 3, 3, 3, 6, 7], jnp.int32)
    got = jax.jit(match_prior)(po, pc)
    np.testing.assert_allclose(np.asarray(got), [1 / 4, 1 / 4, 1 / 2, 1 / 9, 1 / 9, 1 / 9, 1 / 3, 1 / 3], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(match_prior(po, jnp.arange(8))), [1 / 3] * 3 + [1 / 5] * 5, rtol=1e-6)


def test_balanced_matches_are_the_paper_at_zero_and_scale_eq11_by_distinctiveness():
    from tactile_jax.estimation.part_fitting import balanced_matches
    m, po, Top, _, _ = _scene(0)
    e = jnp.asarray([1.0, 0.5, 0.25, 1 / 3, 1.0], jnp.float32)
    lp = jnp.log(jnp.asarray([0.2, 0.3, 0.1, 0.25, 0.15], jnp.float32))
    f = jax.jit(balanced_matches)
    b0 = f(m, lp, e, SMALL)                                      # β = γ = 0: the paper, bit for bit
    np.testing.assert_array_equal(np.asarray(b0.weight), np.asarray(m.weight))
    w = np.asarray(m.weight)
    want_log = np.where(w > 0, np.log(np.where(w > 0, w, 1.0)), -np.inf)
    np.testing.assert_array_equal(np.asarray(b0.log_draw), want_log.astype(np.float32))
    p1 = PartFittingParams(n_init=20, t_matches=6, n_rounds=8, q_tries=10, k_tries=20, balance=1.0, distinct_weight=1.0)
    b1 = f(m, lp, e, p1)                                         # the same program: β, γ are data
    part = np.asarray(m.part)
    ok = (part >= 0) & (w > 0)
    np.testing.assert_allclose(np.asarray(b1.weight), np.where(ok, w * np.asarray(e)[np.maximum(part, 0)], 0), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(b1.log_draw)[ok], np.log(w[ok]) + np.asarray(lp)[part[ok]], rtol=1e-5)
    assert np.all(np.asarray(b1.log_draw)[~ok] == -np.inf)
    assert f._cache_size() == 1
    # eq. 11 with γ = 1 against a hand sum: Σ W · e_p · pts_r / max pts · Error_r
    member = jnp.asarray([True, True, False, False])
    match = jnp.asarray([0, 1, 0, 0], jnp.int32)
    err = jnp.asarray([1.0, 0.5, 0.0, 0.0])
    pts = np.asarray(m.n_points, float)
    hand = (w[0, 0] * float(e[part[0, 0]]) * pts[0] / pts.max() * 1.0
            + w[1, 1] * float(e[part[1, 1]]) * pts[1] / pts.max() * 0.5)
    np.testing.assert_allclose(float(calculate_weight(member, match, err, b1)), hand, rtol=1e-5)
    with pytest.raises(ValueError, match="fitting.balance"):
        PartFittingParams(balance=1.5)


def test_balance_removes_the_part_count_bias_of_the_draws():
    """The same evidence for a 4-part and a 20-part object: one region, every part of both fits
    it equally (the flat weights measured at scale, experiments/results/edges_parts.md). Eq. 11
    then ties every hypothesis, so the answer is the object drawn first: by the paper's draws
    (∝ W) the 20-part object with chance 20/24, by the balanced draws (∝ W · π, β = 1) 1/2."""
    from tactile_jax.estimation.part_fitting import balanced_matches, match_prior
    rng = np.random.default_rng(0)
    po = jnp.asarray([0] * 4 + [1] * 20, jnp.int32)
    P, G = 24, 2
    Top = jnp.asarray(np.stack([_pose(rng) for _ in range(P)]), jnp.float32)
    part = np.full((G, P), -1, np.int32)
    part[0] = np.arange(P)
    Tm = np.tile(np.eye(4, dtype=np.float32), (G, P, 1, 1))
    Tm[0] = np.stack([_pose(rng, 0.2) for _ in range(P)])
    w = np.zeros((G, P), np.float32)
    w[0] = 1.0 / P
    m = PartMatches(jnp.asarray(part), jnp.asarray(Tm), jnp.asarray(w), jnp.asarray([50, 0]),
                    jnp.asarray([True, False]))
    lp = jnp.log(match_prior(po, jnp.arange(P, dtype=jnp.int32)))
    small = PartFittingParams(n_init=4, t_matches=P, n_rounds=1, q_tries=4, k_tries=4)
    balanced = PartFittingParams(n_init=4, t_matches=P, n_rounds=1, q_tries=4, k_tries=4, balance=1.0)

    @jax.jit
    def answers(keys, prm):
        mb = balanced_matches(m, lp, jnp.ones(P), prm)
        return jax.vmap(lambda k: best_hypothesis(part_fitting(k, mb, po, Top, prm))[0])(keys)

    keys = jax.random.split(jax.random.key(0), 600)
    share = [float(np.mean(np.asarray(answers(keys, prm)) == 1)) for prm in (small, balanced)]
    # binomial standard errors at n = 600: 0.015 and 0.020
    print(f"share of answers for the 20-part object: paper {share[0]:.3f}, balanced {share[1]:.3f}")
    assert abs(share[0] - 20 / 24) < 0.06, share
    assert abs(share[1] - 0.5) < 0.07, share
    assert answers._cache_size() == 1
