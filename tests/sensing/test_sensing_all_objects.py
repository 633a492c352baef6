"""Acceptance over the whole built-in database (noise off): make test-slow. The sensing kernels
themselves are checked against trimesh on a few objects in test_tactile.py and test_fusion.py."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

import tactile_jax as tj
from tactile_jax.exploration import random_pad_grasp, random_wrist_pose, steer_until_contact
from tactile_jax.sensing import GROUND, UNDERWATER, Gripper, sensels_inside
from tactile_jax.sensing.fusion import FREE, free_space_cloud
from tactile_jax.sensing.measure import FusionConfig, fuse, init_fused, measure

pytestmark = pytest.mark.slow


def test_batched_grasps_one_compile_contacts_on_surface(db45, true45):
    """384 random grasps (8-9 per object) in one vmapped call: one trace, contacts on the surface.
    (A second call of the same program, which doubled this test's time, is left out: that a
    program compiled once answers the same again is jit's promise, and the suite's
    compile-counting tests check that the run programs are not traced again.)"""
    g = Gripper()
    prof = GROUND.noiseless()

    @jax.jit
    @jax.vmap
    @chex.assert_max_traces(n=1)
    def grasp(key, obj):
        k_pose, k_meas = jax.random.split(key)
        return measure(k_meas, g, true45, prof, obj, jnp.eye(4), random_wrist_pose(k_pose, jnp.zeros(3)))

    chex.clear_trace_counter()
    n = 384
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(11), i))(jnp.arange(n))
    objs = jnp.arange(n) % db45.n_objects
    m = grasp(keys, objs)
    pts, valid = np.asarray(m.points), np.asarray(m.valid)
    assert np.isfinite(pts).all() and np.isfinite(np.asarray(m.signal)).all()
    # the cull flag is conservative (more candidate triangles than slots, not a missed hit);
    # exactness itself is what the distance check below and test_tactile's trimesh check test
    print(f"\npads with a conservative cull overflow: {np.asarray(m.grasp.cull_overflow).mean():.4f}")
    rate = valid.any(1).mean()
    print(f"\nrandom grasps with contact over 45 objects (ground, noise off): {rate:.3f}")
    worst = 0.0
    for o in range(db45.n_objects):
        sel = np.asarray(objs) == o
        P = pts[sel][valid[sel]]
        if len(P):
            d = np.abs(trimesh.proximity.signed_distance(db45.mesh(o), P))
            worst = max(worst, float(d.max()))
    print(f"largest contact-to-surface distance: {worst * 1e3:.4f} mm")
    assert worst < 5e-4


def test_free_space_never_inside_an_object(db45, true45):
    """Three palm-first grasps per object (noiseless), with the open hand's approach marked free
    too (FusionConfig.approach_free, which probes every face of the hand's boxes) and the grid's
    clearance kept: no free-space point and no free cell near the object lies inside it
    (trimesh's signed distance of the true mesh), and no cell's clearance exceeds its true
    distance to the surface by more than 1 mm (the closing and approach sweeps are certified)."""
    g = Gripper()
    prof = GROUND.noiseless()
    cfg = FusionConfig(approach_free=True, free_clearance=True)

    def run(key, obj):
        fused = init_fused(jnp.zeros(3), cfg)

        def step(fused, k):
            k_pose, k_meas = jax.random.split(k)
            m = measure(k_meas, g, true45, prof, obj, jnp.eye(4), random_wrist_pose(k_pose, jnp.zeros(3)), cfg)
            return fuse(fused, m, g, cfg), None

        fused, _ = jax.lax.scan(step, fused, jax.random.split(key, 3))
        return free_space_cloud(fused.occ, fused.cloud), fused.occ

    # nine objects at a time (lax.map's batch_size: the same vmapped kernel, scanned over five
    # batches): all 45 at once held 12.4 GB, which with the other worker's tests exhausted CI's 24 GiB
    (free, mask), occ = jax.jit(lambda keys, objs: jax.lax.map(
        lambda a: run(*a), (keys, objs), batch_size=9))(
        jax.random.split(jax.random.key(5), db45.n_objects), jnp.arange(db45.n_objects))
    state, origin, res = np.asarray(occ.state), np.asarray(occ.origin), np.asarray(occ.res)
    clear = np.asarray(occ.clear)
    sample = np.random.default_rng(0)
    near_cells = 0
    for o in range(db45.n_objects):
        mesh = db45.mesh(o)
        # PC_free (wholly free 4 cm cubes: few points) and, the stronger check, the free cells
        # themselves near the object (within its bounds + 1 cm), up to 300 of them per object
        F = np.asarray(free[o])[np.asarray(mask[o])]
        idx = np.argwhere(state[o] == FREE)
        cells = origin[o] + (idx + 0.5) * res[o]
        lo, hi = mesh.bounds[0] - 0.01, mesh.bounds[1] + 0.01
        near = np.all((cells >= lo) & (cells <= hi), -1)
        near_cells += near.sum()
        pick = sample.permutation(near.sum())[:300]
        cells, c_clear = cells[near][pick], clear[o][tuple(idx[near][pick].T)]
        P = np.concatenate([F, cells])
        if len(P):
            sd = trimesh.proximity.signed_distance(mesh, P)              # positive inside
            assert sd.max() <= 1e-9, (db45.names[o], sd.max())   # on the surface is not inside
            assert (c_clear <= -sd[len(F):] + 1e-3).all(), (db45.names[o], (-sd[len(F):] - c_clear).min())
    assert near_cells > 45 * 20


def test_pad_first_grasps_make_contact_on_all_objects(db45, true45):
    """Acceptance: ≥ 90 % of grasps make contact, here for the hardest case (underwater: only the
    middle distal pad reports, 5 mm / 1° wrist error), two grasps per object. Then, on the same
    program (the profile is traced), the ground profile with its noise off: no reported contact
    comes from a hand partly inside the object, and the contacts lie on the mesh (within 0.5 mm,
    but for the sensels pressed beyond the signal peak, which eq. 1 reads as less pressed: by at
    most what a fully pressed sensel is misread by, (foam − peak) + drop · peak)."""
    g = Gripper()

    def grasp(key, obj, prof):
        m, tries = steer_until_contact(
            key, lambda k: random_pad_grasp(k, g, true45, obj, jnp.eye(4), prof.lead_pad),
            lambda k, plan: measure(k, g, true45, prof, obj, jnp.eye(4), plan), 3)
        inside = sensels_inside(g, true45, obj, jnp.eye(4), m.grasp.pad_R, m.grasp.pad_t)
        return m.valid.any(), m.valid.reshape(6, -1).any(1), tries, m.points, m.valid, inside, m.grasp.compression

    n = 2 * db45.n_objects
    objs = jnp.arange(n) % db45.n_objects
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(3), i))(jnp.arange(n))
    # 18 grasps at a time (lax.map's batch_size, the same vmapped kernel scanned over five
    # batches): all 90 at once held 11.9 GB, too much beside the other CI worker's tests
    f = jax.jit(lambda keys, objs, prof: jax.lax.map(lambda a: grasp(*a, prof), (keys, objs), batch_size=18))
    # the profiles as traced leaves of one dtype each (tj.traced): one compiled program serves both
    hit, per_pad, tries, *_ = map(np.asarray, f(keys, objs, tj.traced(UNDERWATER)))
    print(f"\nunderwater pad-first contact rate: {hit.mean():.3f}, mean tries {tries.mean():.2f}")
    assert hit.mean() >= 0.9
    assert not per_pad[:, [0, 2, 3, 4, 5]].any()             # only the middle distal pad reports
    assert (tries >= 1).all() and (tries <= 3).all()

    hit, _, _, pts, valid, inside, comp = map(np.asarray, f(keys, objs, tj.traced(GROUND.noiseless())))
    assert f._cache_size() == 1
    assert hit.mean() >= 0.9
    assert not (inside.reshape(n, -1) & valid).any()
    peak = GROUND.peak_frac * g.pad.foam
    for k in range(n):
        mesh = db45.mesh(int(objs[k]))
        P, c = pts[k][valid[k]], comp[k].reshape(-1)[valid[k]]
        if len(P):
            d = trimesh.proximity.closest_point(mesh, P)[1]
            assert d[c <= peak].max(initial=0) < 5e-4, (db45.names[int(objs[k])], d[c <= peak].max())
            assert d.max() < (g.pad.foam - peak) + GROUND.drop * peak + 5e-4, (db45.names[int(objs[k])], d.max())
