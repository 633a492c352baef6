"""Next-best touch (issue 26): the expected-information-gain score and the distinct hypotheses,
against brute-force NumPy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp

from tactile_jax.exploration.info_gain import distinct_hypotheses, expected_information_gain


def _eig_numpy(log_w: np.ndarray, log_lik: np.ndarray) -> float:
    """H(w) − Σ_i w_i H(w | y_i) by enumeration over the live hypotheses (float64)."""
    live = np.isfinite(log_w)
    lw = log_w[live] - logsumexp(log_w[live])
    ll = log_lik[np.ix_(live, live)]
    w = np.exp(lw)
    h = lambda p: -sum(x * np.log(x) for x in p if x > 0)
    expected = 0.0
    for i in range(len(w)):          # hypothesis i true: it predicts y_i
        post = lw + ll[i]
        post = np.exp(post - logsumexp(post))
        expected += w[i] * h(post)
    return h(w) - expected


def test_expected_gain_matches_brute_force_on_three_hypotheses(rng):
    f = jax.jit(expected_information_gain)
    for trial in range(20):
        log_w = np.log(rng.dirichlet(np.ones(3)))
        log_lik = -rng.exponential(2.0, (3, 3))
        got = float(f(jnp.asarray(log_w, jnp.float32), jnp.asarray(log_lik, jnp.float32)))
        np.testing.assert_allclose(got, _eig_numpy(log_w, log_lik), rtol=1e-4, atol=1e-5)
    # an empty slot (−inf) is left out, whatever its row and column hold
    log_w = np.array([np.log(0.5), np.log(0.3), -np.inf, np.log(0.2)])
    log_lik = -rng.exponential(2.0, (4, 4))
    log_lik[2] = log_lik[:, 2] = 7.0
    got = float(f(jnp.asarray(log_w, jnp.float32), jnp.asarray(log_lik, jnp.float32)))
    np.testing.assert_allclose(got, _eig_numpy(log_w, log_lik), rtol=1e-4, atol=1e-5)


def test_expected_gain_bounds_and_vmap():
    w = jnp.log(jnp.array([0.5, 0.25, 0.25]))
    f = jax.jit(expected_information_gain)
    # every hypothesis predicts what the others do: nothing to learn
    assert abs(float(f(w, jnp.zeros((3, 3))))) < 1e-6
    # each prediction rules the others out: the whole prior entropy is gained
    sep = jnp.where(jnp.eye(3, dtype=bool), 0.0, -1e4)
    h = -float(jnp.sum(jnp.exp(w) * w))
    np.testing.assert_allclose(float(f(w, sep)), h, rtol=1e-5)
    # one hypothesis, or none: 0, not NaN
    one = jnp.array([0.0, -jnp.inf, -jnp.inf])
    assert float(f(one, sep)) == 0.0
    assert float(f(jnp.full(3, -jnp.inf), sep)) == 0.0
    # candidates vmapped equal single calls
    lls = jnp.stack([jnp.zeros((3, 3)), sep, 0.5 * sep])
    batch = jax.jit(jax.vmap(expected_information_gain, in_axes=(None, 0)))(w, lls)
    np.testing.assert_allclose(np.asarray(batch), [float(f(w, x)) for x in lls], rtol=1e-6, atol=1e-7)


def _distinct_numpy(obj, T, log_w, m, tol_pos, tol_rot):
    """Greedy merging by falling weight, by loops."""
    slots = []                                   # [obj, T, weights]
    for i in np.argsort(-np.where(obj >= 0, log_w, -np.inf), kind="stable"):
        if obj[i] < 0 or not np.isfinite(log_w[i]):
            continue
        for s in slots:
            ang = Rotation.from_matrix(s[1][:3, :3].T @ T[i][:3, :3]).magnitude()
            if s[0] == obj[i] and np.linalg.norm(s[1][:3, 3] - T[i][:3, 3]) < tol_pos and ang < tol_rot:
                s[2].append(log_w[i])
                break
        else:
            if len(slots) < m:
                slots.append([obj[i], T[i], [log_w[i]]])
    lw = np.array([logsumexp(s[2]) for s in slots])
    return [s[0] for s in slots], [s[1] for s in slots], lw - logsumexp(lw)


def test_distinct_hypotheses_merge_copies_like_a_loop(rng):
    base = np.tile(np.eye(4), (5, 1, 1))
    base[:, :3, :3] = Rotation.random(5, random_state=rng).as_matrix()
    base[:, :3, 3] = rng.normal(size=(5, 3)) * 0.05
    pick = rng.integers(0, 5, 40)                # resampled copies of 5 beliefs, a little moved
    T = base[pick].copy()
    T[:, :3, 3] += rng.normal(size=(40, 3)) * 3e-4
    obj = np.array([0, 0, 1, 2, 1])[pick].astype(np.int32)
    obj[:3] = -1                                  # dead particles
    log_w = rng.normal(size=40)
    for m in (3, 8):
        o, Tm, lw = jax.jit(distinct_hypotheses, static_argnums=3)(
            jnp.asarray(obj), jnp.asarray(T, jnp.float32), jnp.asarray(log_w, jnp.float32), m)
        o_np, T_np, lw_np = _distinct_numpy(obj, T, log_w, m, 0.003, 0.1)
        k = len(o_np)
        assert k == min(m, len(set(pick[3:].tolist())))
        np.testing.assert_array_equal(np.asarray(o)[:k], o_np)
        assert (np.asarray(o)[k:] == -1).all() and np.isneginf(np.asarray(lw)[k:]).all()
        np.testing.assert_allclose(np.asarray(Tm)[:k], np.stack(T_np), atol=1e-6)
        np.testing.assert_allclose(np.asarray(lw)[:k], lw_np, atol=1e-5)


def test_a_grasp_that_separates_two_hypotheses_gains_more_than_one_where_they_agree(db45, true45):
    """Hemisphere (r 6 cm, dome up, flat face at z = −3 cm) or sphere (r 5 cm, lowered 2 cm so that
    both top out at z = 3 cm), equally believed, the underwater profile's one sensing pad: pressed
    down on the apex, the pad touches both within a fraction of a millimetre; pressed up on the
    flat face, it meets the hemisphere there, where the sphere's hand would be inside the sphere
    (it reaches down to z = −7 cm). The flat face tells them apart (≥ ½ log 2 nats: the
    hemisphere, if true, is certain after it), the apex hardly."""
    from tactile_jax.exploration import InfoGainParams, plan_gain
    from tactile_jax.exploration.surface_grasp import plan_pad_grasp
    from tactile_jax.sensing import UNDERWATER, Gripper
    g = Gripper()
    h, s = db45.index("hemisphere"), db45.index("sphere")
    hyp = (jnp.array([h, s]), jnp.stack([jnp.eye(4), jnp.eye(4).at[2, 3].set(-0.02)]), jnp.log(jnp.array([0.5, 0.5])))

    @jax.jit
    def gain(geom, field, p, facing, params):
        # 16 draws of the pre-grasp (closing, roll, offset) at the one target, planned on the
        # hemisphere: the first clear one
        plan = plan_pad_grasp(jax.random.key(1), g, geom, jnp.int32(h), jnp.eye(4), jnp.tile(p, (16, 1)),
                              jnp.tile(facing, (16, 1)), UNDERWATER.lead_pad)
        return plan_gain(plan, g, geom, field, *hyp, UNDERWATER, params), plan.clear

    pure = InfoGainParams()
    at = {"dome": (jnp.array([0.0, 0.0, 0.03]), jnp.array([0.0, 0.0, -1.0])),
          "flat": (jnp.array([0.0, 0.0, -0.03]), jnp.array([0.0, 0.0, 1.0]))}
    dome, dome_clear = gain(true45, db45.field, *at["dome"], pure)
    flat, flat_clear = gain(true45, db45.field, *at["flat"], pure)
    assert bool(dome_clear) and bool(flat_clear)
    assert 0.5 * np.log(2) - 1e-3 <= float(flat) <= np.log(2) + 1e-5, float(flat)
    assert float(dome) < 0.25 * float(flat), (float(dome), float(flat))
    # contact_bonus (traced: the same program) adds bonus × Σ_i w_i · contacts(y_i): with
    # weights ½ the added count is a positive multiple of ½. On the dome both hypotheses predict
    # contacts; on the flat face only the hemisphere does (the sphere's hand would be inside it)
    for where, pure_gain in (("dome", dome), ("flat", flat)):
        bonus, _ = gain(true45, db45.field, *at[where], InfoGainParams(contact_bonus=0.25))
        added = (float(bonus) - float(pure_gain)) / 0.25
        assert added >= 1.0 and abs(2 * added - round(2 * added)) < 1e-3, (where, added)


@pytest.mark.slow      # a next-best-touch program of its own, 35 s of make test's 15 minutes: make test-slow
def test_next_best_touch_never_reads_the_object_on_the_table(db45, true45):
    """The choice from a belief of sphere and hemisphere (random, anchored and cone candidates) is
    the same whatever the table object's geometry holds: here the mug's entry of the geometry
    (the object on the table, no hypothesis) is replaced by the cuboid's, and the chosen grasp,
    its gain and every candidate's gain stay bit for bit. The gains are finite where a candidate
    is clear."""
    from tactile_jax.exploration import InfoGainParams, cone_directions
    from tactile_jax.runs import RunConfig, next_best_touch
    from tactile_jax.sensing import UNDERWATER, Gripper
    from tactile_jax.sensing.measure import init_fused
    g = Gripper()
    h, s, mug, cub = (db45.index(n) for n in ("hemisphere", "sphere", "mug", "cuboid"))
    T = jnp.stack([jnp.eye(4), jnp.eye(4).at[2, 3].set(-0.02)] * 4)
    belief = (jnp.array([h, s] * 4, jnp.int32), T, jnp.log(jnp.full(8, 1 / 8)))
    # one of the two random candidates aimed near the contact cloud (anchored): both planners
    cfg = RunConfig(strategy="info_gain", info_gain=InfoGainParams(n_candidates=4, n_hypotheses=2, plan_targets=8,
                                                                   anchored=1))
    cloud = init_fused(jnp.zeros(3), cfg.fusion).cloud
    swapped = jax.tree.map(lambda a: a.at[mug].set(a[cub]) if a.ndim and a.shape[0] == db45.n_objects else a, true45)
    f = jax.jit(lambda geom: next_best_touch(jax.random.key(2), cloud, geom, g, UNDERWATER, cfg, cone_directions(),
                                             belief, db45))
    (plan_a, live_a, ch_a), (plan_b, live_b, ch_b) = f(true45), f(swapped)
    assert bool(live_a) and bool(live_b)
    np.testing.assert_array_equal(np.asarray(ch_a.gain), np.asarray(ch_b.gain))
    np.testing.assert_array_equal(np.asarray(plan_a.T_eef), np.asarray(plan_b.T_eef))
    assert int(ch_a.best) == int(ch_b.best)
    assert sorted(np.asarray(ch_a.hyp_obj).tolist()) == sorted([h, s])      # copies merged: 2 hypotheses
    gain = np.asarray(ch_a.gain)
    assert np.isfinite(gain[np.asarray(ch_a.plans.clear)]).all()
    assert np.isneginf(gain[~np.asarray(ch_a.plans.clear)]).all()


def test_bad_settings_name_their_field():
    from tactile_jax.config import ConfigError, from_dict
    from tactile_jax.exploration import InfoGainParams
    from tactile_jax.runs import RunConfig
    for bad, field in (({"n_candidates": 0}, "n_candidates"), ({"scale": -1.0}, "scale"),
                       ({"d_free": -0.1}, "d_free"), ({"n_hypotheses": 2.5}, "n_hypotheses"),
                       ({"contact_bonus": -0.5}, "contact_bonus"), ({"anchored": 9}, "anchored"),
                       ({"anchor_distance": -0.01}, "anchor_distance")):
        with pytest.raises(ConfigError, match=f"exploration.info_gain.{field}"):
            from_dict(InfoGainParams, bad, "exploration.info_gain")
    with pytest.raises(ValueError, match="estimator=bricppf"):
        RunConfig(strategy="info_gain", estimator="batch_ransac")


def test_anchored_targets_lie_at_the_distance_asked_from_the_cloud(db45, true45):
    """anchored_targets against a SciPy oracle: of the pool of random surface points of the
    hypothesis (the same draw as random_surface_targets), the n whose nearest-cloud distance
    (cKDTree over the cloud's filled slots) is nearest the distance asked; an empty cloud takes
    the first n of the pool; under jit, vmapped over keys equal to single calls."""
    from scipy.spatial import cKDTree
    from tactile_jax.exploration.info_gain import anchored_targets
    from tactile_jax.exploration.surface_grasp import random_surface_targets
    from tactile_jax.sensing.fusion import add_points, empty_cloud
    o = db45.index("mug")
    T = jnp.eye(4).at[:3, 3].set(jnp.array([0.02, -0.01, 0.0]))
    pts = np.asarray(random_surface_targets(jax.random.key(9), true45, o, T, 40)[0])[:20]
    cloud = add_points(empty_cloud(256), jnp.asarray(pts), jnp.ones(20, bool), 0.003)
    n, pool, dist = 6, 4, 0.02
    f = jax.jit(lambda k, c, d: anchored_targets(k, true45, o, T, c, n, d, pool))
    key = jax.random.key(3)
    p, nrm = map(np.asarray, f(key, cloud, dist))
    cand, cand_n = map(np.asarray, random_surface_targets(key, true45, o, T, pool * n))
    filled = np.asarray(cloud.points)[np.asarray(cloud.mask)]
    d = cKDTree(filled).query(cand)[0]
    want = np.sort(np.abs(d - dist))[:n]
    got = np.abs(cKDTree(filled).query(p)[0] - dist)
    np.testing.assert_allclose(np.sort(got), want, atol=1e-5)
    # each chosen point is one of the pool's, with its own normal
    j = [int(np.argmin(np.linalg.norm(cand - q, axis=1))) for q in p]
    np.testing.assert_allclose(cand[j], p, atol=1e-6)
    np.testing.assert_allclose(cand_n[j], nrm, atol=1e-6)
    # an empty cloud: the pool's first n
    p0 = np.asarray(f(key, empty_cloud(256), dist)[0])
    np.testing.assert_allclose(np.sort(p0, axis=0), np.sort(cand[:n], axis=0), atol=1e-6)
    keys = jax.random.split(jax.random.key(4), 2)
    vm = jax.jit(jax.vmap(lambda k: anchored_targets(k, true45, o, T, cloud, n, dist, pool)))(keys)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(vm[0][i]), np.asarray(f(keys[i], cloud, dist)[0]), atol=1e-6)
