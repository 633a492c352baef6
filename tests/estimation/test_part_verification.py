"""Whole-object verification of recognition by parts (part_recognition.verify_objects,
object_candidates), against a cKDTree eq. 6 and NumPy pose products."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tactile_jax.estimation.part_fitting import PartHypotheses
from tactile_jax.estimation.part_recognition import (PartRecognitionParams, PartStepInfo, init_object_memory,
                                                     object_candidates, verify_objects)

PARAMS = PartRecognitionParams()


def _pose(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def _eq6(db, o, T, pts):
    """Eq. 6 (d_outlier = BRICPPF's) of world points on object o at T, exact nearest neighbours."""
    fine = np.asarray(db.fine_points[o])[np.asarray(db.fine_mask[o])]
    inv = np.linalg.inv(T)
    d, _ = cKDTree(fine).query(pts @ inv[:3, :3].T + inv[:3, 3])
    d_out = PARAMS.bricppf.d_outlier
    return -np.mean(np.minimum(d / d_out, 1.0) ** 2)


def _scene(db45, seed=0):
    """Contacts on object a's surface at T_true; proposals: a 1 cm / 8° off, b at T_true."""
    rng = np.random.default_rng(seed)
    a, b = db45.names.index("cuboid"), db45.names.index("cylinder_r4_h10")
    T_true = _pose(rng.normal(size=3), [0.02, -0.01, 0.05])
    fine = np.asarray(db45.fine_points[a])[np.asarray(db45.fine_mask[a])]
    p_obj = fine[rng.choice(len(fine), 300, replace=False)]
    contacts = np.zeros((400, 3))
    contacts[:300] = p_obj @ T_true[:3, :3].T + T_true[:3, 3]
    mask = np.arange(400) < 300
    off = T_true @ _pose(np.radians(8.0) * np.array([0.6, 0.0, 0.8]), [0.006, -0.008, 0.0])
    cand_obj = np.array([a, b, -1], np.int32)
    cand_T = np.stack([off, T_true, np.eye(4)])
    return a, b, T_true, contacts, mask, cand_obj, cand_T


@pytest.fixture(scope="module")
def verify(db45):
    """verify_objects on db45, jitted once: the vmap test's single calls reuse the program of
    the first test (same shapes)."""
    # the database an argument, not constants folded into the program (a shorter compile)
    f = jax.jit(lambda db, mem, co, cT, c, m: verify_objects(mem, co, cT, c, m, db, PARAMS))
    return functools.partial(f, db45)


def test_verification_picks_the_object_whose_surface_holds_every_contact(db45, verify):
    a, b, T_true, contacts, mask, cand_obj, cand_T = _scene(db45)
    # the 300 contacts fit in eval_contacts (512): the evaluation contacts are all of them
    assert mask.sum() <= PARAMS.bricppf.eval_contacts
    f = verify
    args = (jnp.asarray(cand_obj), jnp.asarray(cand_T, jnp.float32), jnp.asarray(contacts, jnp.float32),
            jnp.asarray(mask))
    mem, obj, T, score = f(init_object_memory(db45.n_objects), *args)
    assert int(obj) == a
    T = np.asarray(T, float)
    D = np.linalg.inv(T_true) @ T
    assert np.linalg.norm(D[:3, 3]) < 0.002, D[:3, 3]                  # ICP took the 1 cm, 8° off pose home
    assert np.degrees(np.linalg.norm(Rotation.from_matrix(D[:3, :3]).as_rotvec())) < 1.0
    # the score is eq. 6 of the polished pose (the field's distance is within a few mm of the
    # exact one near the surface: eq. 6 changes by < 2 d Δd / d_out²)
    assert abs(float(score) - _eq6(db45, a, T, contacts[mask])) < 2e-4
    seen = np.asarray(mem.seen)
    assert seen[a] and seen[b] and seen.sum() == 2
    # the memory keeps every seen object's score of this step (a's is the answer's), −inf elsewhere
    mem_s = np.asarray(mem.score)
    assert mem_s[a] == pytest.approx(float(score), abs=1e-7) and np.isfinite(mem_s[b]) and mem_s[b] < mem_s[a]
    assert np.all(np.isneginf(mem_s[~seen]))
    # b's remembered pose scores below a's, and the memory answers alone when nothing new comes
    none = (jnp.full(3, -1, jnp.int32),) + args[1:]
    mem2, obj2, T2, score2 = f(mem, *none)
    assert int(obj2) == a and np.asarray(mem2.seen).sum() == 2
    np.testing.assert_allclose(np.asarray(T2), T, atol=5e-4)
    # with nothing proposed and nothing remembered: no answer
    _, obj3, T3, score3 = f(init_object_memory(db45.n_objects), *none)
    assert int(obj3) == -1 and not np.isfinite(float(score3))
    np.testing.assert_array_equal(np.asarray(T3), np.eye(4))


def test_verification_vmap_equals_single_calls(db45, verify):
    scenes = [_scene(db45, s) for s in range(3)]
    stack = lambda i: jnp.asarray(np.stack([s[i] for s in scenes]))
    co, cT, c, m = stack(5), stack(6).astype(jnp.float32), stack(3).astype(jnp.float32), stack(4)
    mem0 = init_object_memory(db45.n_objects)
    batched = jax.jit(jax.vmap(verify.func, in_axes=(None, None, 0, 0, 0, 0)))(db45, mem0, co, cT, c, m)
    for i in range(3):
        single = verify(mem0, co[i], cT[i], c[i], m[i])
        for x, y in zip(jax.tree.leaves(single), jax.tree.leaves(batched)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y)[i], atol=1e-5)


def test_object_candidates_against_numpy():
    rng = np.random.default_rng(4)
    O, G, k, S = 3, 2, 2, 5
    part_object = np.array([0, 0, 1, 2], np.int32)
    T_obj_part = np.stack([_pose(rng.normal(size=3), rng.normal(size=3) * 0.05) for _ in range(4)])
    h_obj = np.array([0, 1, 0, -1, 1], np.int32)
    h_w = np.array([0.2, 0.5, 0.7, 0.9, 0.1])
    h_T = np.stack([_pose(rng.normal(size=3), rng.normal(size=3)) for _ in range(S)])
    top_parts = np.array([[1, -1], [3, 2]], np.int32)
    top_T = np.stack([[_pose(rng.normal(size=3), rng.normal(size=3)) for _ in range(k)] for _ in range(G)])
    hyp = PartHypotheses(jnp.asarray(h_obj), jnp.asarray(h_T, jnp.float32), jnp.zeros((S, G), bool),
                         jnp.zeros((S, G), jnp.int32), jnp.zeros((S, G)), jnp.asarray(h_w, jnp.float32))
    z = jnp.zeros(G)
    info = PartStepInfo(jnp.int32(0), jnp.eye(4), jnp.float32(0), jnp.ones(G, bool), z, jnp.asarray(top_parts),
                        jnp.asarray(top_T, jnp.float32), z, z > 0, z > 0, jnp.zeros((G, 4), bool), hyp)
    obj, T = jax.jit(object_candidates, static_argnums=3)(info, jnp.asarray(part_object),
                                                          jnp.asarray(T_obj_part, jnp.float32), O)
    # each object's best hypothesis by eq. 11 (object 2 has none), then each region's top parts
    np.testing.assert_array_equal(np.asarray(obj), [0, 1, -1, 0, -1, 2, 1])
    np.testing.assert_allclose(np.asarray(T[0]), h_T[2], atol=1e-6)
    np.testing.assert_allclose(np.asarray(T[1]), h_T[1], atol=1e-6)
    for c, (g, j) in zip((3, 5, 6), ((0, 0), (1, 0), (1, 1))):
        want = top_T[g, j] @ np.linalg.inv(T_obj_part[top_parts[g, j]])
        np.testing.assert_allclose(np.asarray(T[c]), want, atol=1e-5)


def test_free_inside_term_counts_free_points_deep_inside_against_trimesh(db45):
    """Eq. 10's inside rule alone: −λ per free point more than the margin inside the object
    (trimesh's signed distance as the oracle; points within 3 mm of the margin's depth, where
    the field's inside vote and distance are not exact, are left out of the sample)."""
    from tactile_jax.estimation.likelihood import log_free_inside_likelihood
    from tactile_jax.objects.catalog import make_object
    rng = np.random.default_rng(5)
    o = db45.names.index("cuboid")
    mesh = make_object("cuboid")
    fine = np.asarray(db45.fine_points[o])[np.asarray(db45.fine_mask[o])]
    assert np.abs(mesh.nearest.signed_distance(fine[:200])).max() < 1e-3      # one frame
    T = _pose([0.3, -0.2, 0.5], [0.01, 0.02, -0.03])
    lo, hi = mesh.bounds
    p_obj = np.concatenate([rng.uniform(lo - 0.03, hi + 0.03, (2000, 3)), rng.uniform(lo, hi, (2000, 3))])
    depth = mesh.nearest.signed_distance(p_obj)                                # > 0 inside
    margin, lam = 0.01, 0.02
    keep = (np.abs(depth - margin) > 0.003) & (np.abs(depth) > 0.003)
    p_obj, depth = p_obj[keep], depth[keep]
    assert (depth > margin).sum() > 50 and (depth < 0).sum() > 50
    free = p_obj @ T[:3, :3].T + T[:3, 3]
    mask = rng.random(len(free)) < 0.9
    f = jax.jit(lambda db, fr, m: log_free_inside_likelihood(db.field, db.fine_points, db.fine_normals, o,
                                                             jnp.asarray(T, jnp.float32), fr, m, margin, lam))
    got = float(f(db45, jnp.asarray(free, jnp.float32), jnp.asarray(mask)))
    want = -lam * np.sum(mask & (depth > margin))
    assert got == pytest.approx(want, abs=0.5 * lam), (got, want)


def _memory(n, entries):
    """An ObjectMemory of n objects holding {object: (T_world_obj, score)}."""
    from tactile_jax.estimation.part_recognition import ObjectMemory
    T = np.tile(np.eye(4), (n, 1, 1))
    seen, score = np.zeros(n, bool), np.full(n, -np.inf)
    for o, (T_o, s_o) in entries.items():
        T[o], seen[o], score[o] = T_o, True, s_o
    return ObjectMemory(jnp.asarray(T, jnp.float32), jnp.asarray(seen), jnp.asarray(score, jnp.float32))


def test_rank_in_context_puts_the_verified_objects_fitting_parts_first(db45):
    """db45's 45 entries stand in for parts of three objects (part p of object p mod 3). The
    region's contacts lie on part a at the verified object's placement of it: a comes first,
    the region's own ranking follows (a not repeated); the object's other parts, placed elsewhere,
    do not fit and stay out; a wrong verified object, or none, leaves the region's ranking as it
    was. A region that lies half on part a and half on part b (of another object) is both parts'
    by context_share (not by eq. 6, which the far half fails): the better-scored object's part
    comes first."""
    from tactile_jax.estimation.part_recognition import rank_in_context
    rng = np.random.default_rng(6)
    P = db45.n_objects
    part_object = np.arange(P) % 3
    T_obj_part = np.stack([_pose(rng.normal(size=3), rng.normal(size=3) * 0.2) for _ in range(P)])
    a, b = db45.names.index("cuboid"), db45.names.index("sphere")
    assert part_object[a] != part_object[b]
    oa, ob = int(part_object[a]), int(part_object[b])
    T_world_obj = _pose([0.1, 0.4, -0.3], [0.0, 0.05, 0.02])
    T_world_ob = _pose([-0.7, 0.2, 0.5], [0.3, -0.2, 0.1])              # b far from a

    def on(o, T_wp, n):
        fine = np.asarray(db45.fine_points[o])[np.asarray(db45.fine_mask[o])]
        return fine[rng.choice(len(fine), n, replace=False)] @ T_wp[:3, :3].T + T_wp[:3, 3]

    T_wa, T_wb = T_world_obj @ T_obj_part[a], T_world_ob @ T_obj_part[b]
    contacts = np.zeros((300, 3))
    contacts[:250] = on(a, T_wa, 250)
    mask = np.arange(300) < 250
    half = contacts.copy()
    half[125:250] = on(b, T_wb, 125)
    top = np.array([7, a, 11, -1, -1], np.int32)
    top_T = np.stack([_pose(rng.normal(size=3), rng.normal(size=3)) for _ in range(5)])
    f = jax.jit(lambda mem, c, prm: rank_in_context(jax.random.key(0), jnp.asarray(top),
                                                    jnp.asarray(top_T, jnp.float32), mem,
                                                    jnp.asarray(c, jnp.float32), jnp.asarray(mask), db45,
                                                    jnp.asarray(part_object), jnp.asarray(T_obj_part, jnp.float32),
                                                    prm))
    parts, T = f(_memory(3, {oa: (T_world_obj, -0.01)}), contacts, PARAMS)
    np.testing.assert_array_equal(np.asarray(parts), [a, 7, 11, -1, -1])
    np.testing.assert_allclose(np.asarray(T[0]), T_wa, atol=1e-5)               # at the object's placement
    np.testing.assert_allclose(np.asarray(T[1:3]), top_T[[0, 2]], atol=1e-6)
    wrong, T_w = f(_memory(3, {(oa + 1) % 3: (T_world_obj, -0.01)}), contacts, PARAMS)
    np.testing.assert_array_equal(np.asarray(wrong), [7, a, 11, -1, -1])
    np.testing.assert_allclose(np.asarray(T_w[:3]), top_T[:3], atol=1e-6)
    none, _ = f(_memory(3, {}), contacts, PARAMS)
    np.testing.assert_array_equal(np.asarray(none), [7, a, 11, -1, -1])
    # half on a, half on b: both objects' parts, the better score (b's) first
    both = _memory(3, {oa: (T_world_obj, -0.02), ob: (T_world_ob, -0.01)})
    prm = PartRecognitionParams(context_share=0.4)
    parts2, T2 = f(both, half, prm)
    np.testing.assert_array_equal(np.asarray(parts2), [b, a, 7, 11, -1])
    np.testing.assert_allclose(np.asarray(T2[0]), T_wb, atol=1e-5)
    np.testing.assert_allclose(np.asarray(T2[1]), T_wa, atol=1e-5)
    # the share rule is what placed them: requiring every contact on the part leaves eq. 6 alone,
    # which neither half passes
    parts3, _ = f(both, half, PartRecognitionParams(context_share=1.0))
    np.testing.assert_array_equal(np.asarray(parts3), [7, a, 11, -1, -1])


def test_object_proposals_are_each_objects_best_batch_ransac_hypothesis(db45):
    """The whole-object proposals (object_proposals = 4): the best Batch RANSAC hypothesis of each
    of the 4 best objects, against NumPy over the same call's hypotheses, for 4 keys; on a clean,
    dense 5 cm patch of the cuboid (a corner: the cubes fit it as well) every key's first
    proposal lies on the patch, its contacts within 3 mm of its surface (root mean square: a stand-in
    cube fits a corner to 2-3 mm, a wrong pose by centimetres), and the cuboid is one of the
    proposals, within 2 mm, for at least one key. Which of the cuboid and a cube comes first on a
    corner is a matter of the build: on one build of the database the cuboid was first for some
    key; on another (2026-12-25) a cube was first for every key, 0.36-0.39 mm from the patch.
    The distances are to the database's fine points
    by exact nearest neighbours, while Batch RANSAC's ICP polish stops at its distance field's
    accuracy (about 1 mm), so a bound of 1 mm held on one build of the database and not on
    another."""
    import dataclasses
    from tactile_jax.estimation.batch_ransac import batch_ransac
    from tactile_jax.estimation.part_recognition import best_objects
    rng = np.random.default_rng(0)
    a = db45.names.index("cuboid")
    fine = np.asarray(db45.fine_points[a])[np.asarray(db45.fine_mask[a])]
    near = fine[np.linalg.norm(fine - fine[rng.integers(len(fine))], axis=1) < 0.05]
    patch = near[rng.choice(len(near), 400, replace=False)]
    T_true = _pose(rng.normal(size=3), [0.02, -0.01, 0.05])
    contacts = np.zeros((512, 3))
    contacts[:400] = patch @ T_true[:3, :3].T + T_true[:3, 3]
    mask = np.arange(512) < 400
    prm = dataclasses.replace(PARAMS, object_proposals=4)

    # ransac_candidates is this composition; one Batch RANSAC in the program gives the oracle its
    # input (the database an argument, not constants folded into the program: a shorter compile)
    def f(db, k, c, m):
        h = batch_ransac(k, db, c, m, prm.object_ransac)
        return h, best_objects(h, prm.object_proposals, db.n_objects)
    keys = jax.random.split(jax.random.key(0), 4)
    hs, (objs, Ts) = jax.jit(jax.vmap(f, in_axes=(None, 0, None, None)))(
        db45, keys, jnp.asarray(contacts, jnp.float32), jnp.asarray(mask))
    fits = []
    for j in range(4):
        h_obj, h_T, h_w = (np.asarray(x[j]) for x in (hs.obj, hs.T_world_obj, hs.log_w))
        best = {}
        for i in np.flatnonzero(np.isfinite(h_w)):
            if h_obj[i] not in best or h_w[i] > h_w[best[h_obj[i]]]:
                best[h_obj[i]] = i
        order = sorted(best, key=lambda o: -h_w[best[o]])[:4]
        assert len(order) == 4
        np.testing.assert_array_equal(np.asarray(objs[j]), order)
        np.testing.assert_allclose(np.asarray(Ts[j]), h_T[[best[o] for o in order]], atol=1e-6)
        fits.append([_eq6(db45, int(objs[j, i]), np.asarray(Ts[j, i], float), contacts[mask]) for i in range(4)])
    rms_mm = np.sqrt(-np.asarray(fits)) * PARAMS.bricppf.d_outlier * 1e3          # (key, proposal)
    assert (rms_mm[:, 0] < 3.0).all(), rms_mm
    on_cuboid = np.asarray(objs) == a
    assert (on_cuboid & (rms_mm < 2.0)).any(), (rms_mm, np.asarray(objs))
