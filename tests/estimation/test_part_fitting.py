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
