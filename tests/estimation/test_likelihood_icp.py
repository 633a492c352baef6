"""Likelihoods (eq. 5-10) against a cKDTree oracle, and ICP acceptance over the 45 objects."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tactile_jax.estimation.icp import icp
from tactile_jax.estimation.likelihood import (contact_error, free_error, log_contact_likelihood,
                                               log_free_likelihood, log_likelihood)


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def test_errors_match_the_paper_cases():
    d = jnp.array([0.0, 0.1, 0.2, 0.5])
    np.testing.assert_allclose(contact_error(d, 0.2), [0.0, 0.25, 1.0, 1.0])
    d = jnp.array([0.0, 0.01, 0.02, 0.03])
    np.testing.assert_allclose(free_error(d, 0.02), [1.0, 0.75, 0.0, 0.0])


def test_likelihoods_match_ckdtree_oracle(db45, rng):
    O = db45.n_objects
    fine = np.asarray(db45.fine_points)
    fmask = np.asarray(db45.fine_mask)
    B, C, Q = 64, 200, 120
    objs = rng.integers(0, O, B)
    Ts = np.stack([_pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.05)
                   for _ in range(B)])
    contacts = rng.normal(size=(B, C, 3)) * 0.06 + Ts[:, None, :3, 3]
    free = rng.normal(size=(B, Q, 3)) * 0.1 + Ts[:, None, :3, 3]
    cmask = rng.random((B, C)) < 0.8
    qmask = rng.random((B, Q)) < 0.8
    # the fields an argument, not constants folded into the program (a shorter compile)
    f = jax.jit(jax.vmap(lambda fld, o, T, c, cm, q, qm: jnp.stack([
        log_contact_likelihood(fld, o, T, c, cm, 0.2),
        log_free_likelihood(fld, o, T, q, qm, 0.02, 0.02),
        log_likelihood(fld, o, T, c, cm, q, qm)]), (None, 0, 0, 0, 0, 0, 0)))
    got = np.asarray(f(db45.field, jnp.asarray(objs), jnp.asarray(Ts, jnp.float32), jnp.asarray(contacts, jnp.float32),
                       jnp.asarray(cmask), jnp.asarray(free, jnp.float32), jnp.asarray(qmask)))
    for b in range(B):
        tree = cKDTree(fine[objs[b]][fmask[objs[b]]])
        inv = np.linalg.inv(Ts[b])
        dc, _ = tree.query(contacts[b] @ inv[:3, :3].T + inv[:3, 3])
        dq, _ = tree.query(free[b] @ inv[:3, :3].T + inv[:3, 3])
        ec = np.where(dc < 0.2, (dc / 0.2) ** 2, 1.0)
        eq = np.where(dq <= 0.02, (0.02 ** 2 - dq ** 2) / 0.02 ** 2, 0.0)
        want_c = -ec[cmask[b]].sum() / cmask[b].sum()
        want_q = -0.02 * eq[qmask[b]].sum()
        # the field's distance is within a few mm of the exact one near the object and a lower
        # bound far away: contact errors change by < 2 d Δd / d_out², free errors by < 2 d Δd / d_th²
        assert abs(got[b, 0] - want_c) < 0.02, (b, got[b, 0], want_c)
        assert abs(got[b, 1] - want_q) < 0.02 * (0.1 * qmask[b].sum() ** 0.5 + 0.05), (b, got[b, 1], want_q)
        assert abs(got[b, 2] - (got[b, 0] + got[b, 1])) < 1e-5
    assert np.isfinite(got).all()


def _add(cloud, T_a, T_b):
    pa = cloud @ T_a[:3, :3].T + T_a[:3, 3]
    pb = cloud @ T_b[:3, :3].T + T_b[:3, 3]
    add = np.linalg.norm(pa - pb, axis=1).mean()
    adds = cKDTree(pb).query(pa)[0].mean()
    return add, adds


def test_icp_converges_from_1cm_10deg_on_all_objects(db45, rng):
    """Acceptance: from a 1 cm / 10° perturbation of noise-free partial clouds, ICP reaches
    ADD < 1 mm (ADD-S for poses that differ by a symmetry of the shape) in ≥ 95 % of trials."""
    O, trials, C = db45.n_objects, 4, 512
    fine = np.asarray(db45.fine_points)
    fmask = np.asarray(db45.fine_mask)
    objs, T_true, T_init, clouds = [], [], [], []
    for o in range(O):
        P = fine[o][fmask[o]]
        for _ in range(trials):
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            part = P[(P - P.mean(0)) @ d > np.quantile((P - P.mean(0)) @ d, 0.5)]    # half the object
            part = part[rng.choice(len(part), C, replace=len(part) < C)]
            T = _pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.05)
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            tdir = rng.normal(size=3)
            delta = _pose(Rotation.from_rotvec(np.radians(10) * axis).as_matrix(), 0.01 * tdir / np.linalg.norm(tdir))
            objs.append(o), T_true.append(T), T_init.append(T @ delta)
            clouds.append(part @ T[:3, :3].T + T[:3, 3])
    run = jax.jit(jax.vmap(lambda db, o, T, c: icp(db.field, db.fine_points, o, T, c, jnp.ones(C, bool),
                                                   db.fine_normals), in_axes=(None, 0, 0, 0)))
    T_est, info = run(db45, jnp.asarray(objs), jnp.asarray(np.stack(T_init), jnp.float32),
                      jnp.asarray(np.stack(clouds), jnp.float32))
    T_est = np.asarray(T_est)
    res = np.array([_add(fine[o][fmask[o]], T_true[i], T_est[i]) for i, o in enumerate(objs)])
    hit = (res[:, 0] < 1e-3) | (res[:, 1] < 1e-3)
    print(f"\nICP: ADD < 1 mm {np.mean(res[:, 0] < 1e-3):.3f}, ADD or ADD-S < 1 mm {hit.mean():.3f}, "
          f"median ADD {np.median(res[:, 0]) * 1e3:.3f} mm, mean iterations {np.asarray(info.iterations).mean():.1f}")
    assert np.isfinite(T_est).all()
    assert hit.mean() >= 0.95
    # vmap equals single calls
    single = np.asarray(jax.jit(lambda db, o, T, c: icp(db.field, db.fine_points, o, T, c, jnp.ones(C, bool),
                                                        db.fine_normals)[0])(
        db45, objs[5], jnp.asarray(T_init[5], jnp.float32), jnp.asarray(clouds[5], jnp.float32)))
    np.testing.assert_allclose(single, T_est[5], atol=1e-5)


def test_free_space_with_per_point_clearance_matches_the_oracle(db45, rng):
    """contact_free_weight with Observation.free_clearance: eq. 9's threshold of each free point is
    min(d_thresh, clearance) (a clearance of 0 makes a point say nothing), against cKDTree."""
    from tactile_jax.estimation import BRICPPFParams, Observation, contact_free_weight

    p = BRICPPFParams()
    o = db45.index("mug")
    T = _pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.03)
    fine = np.asarray(db45.fine_points)[o][np.asarray(db45.fine_mask)[o]]
    pc = fine[rng.permutation(len(fine))[:100]] @ T[:3, :3].T + T[:3, 3]
    free = rng.normal(size=(80, 3)) * 0.05 + T[:3, 3]
    clear = rng.uniform(0.0, 0.03, 80)
    clear[:10] = 0.0
    obs = Observation(jnp.asarray(pc, jnp.float32), jnp.ones(100, bool), jnp.asarray(free, jnp.float32),
                      jnp.ones(80, bool), jnp.asarray(clear, jnp.float32))
    f = jax.jit(lambda db, ob: contact_free_weight(db, p, o, jnp.asarray(T, jnp.float32), ob.contacts,
                                                   ob.contact_mask, ob))
    got = float(f(db45, obs))
    inv = np.linalg.inv(T)
    tree = cKDTree(fine)
    dc, _ = tree.query(pc @ inv[:3, :3].T + inv[:3, 3])
    dq, _ = tree.query(free @ inv[:3, :3].T + inv[:3, 3])
    th = np.minimum(p.d_thresh, clear)
    eq = np.where((dq <= th) & (th > 0), (th ** 2 - dq ** 2) / np.where(th > 0, th, 1.0) ** 2, 0.0)
    want = -np.mean(np.where(dc < p.d_outlier, (dc / p.d_outlier) ** 2, 1.0)) - p.lam * eq.sum()
    assert got == pytest.approx(want, abs=0.01), (got, want)
    # with no clearance given, the paper's threshold for every point
    plain = float(f(db45, obs._replace(free_clearance=None)))
    eq0 = np.where(dq <= p.d_thresh, (p.d_thresh ** 2 - dq ** 2) / p.d_thresh ** 2, 0.0)
    assert plain == pytest.approx(want + p.lam * eq.sum() - p.lam * eq0.sum(), abs=0.01)
    assert plain <= got + 1e-6                                   # the clearance only forgives


def test_free_points_inside_the_object_pay_in_full_with_free_inside(db45, rng):
    """BRICPPFParams.free_inside: eq. 9 with d = 0 for a free point inside the hypothesis's object
    more than inside_margin (here 4 mm) from its surface, against cKDTree distances and trimesh's
    inside test of the true mesh (points more than 8 mm off the surface, where the database's
    inside test is exact for the cuboid). Off, it is the paper's eq. 10, which points deep inside do
    not reach."""
    import trimesh

    from tactile_jax.estimation import BRICPPFParams, Observation, contact_free_weight
    from tactile_jax.objects import make_object

    o = db45.index("cuboid")
    mesh = make_object("cuboid")
    T = _pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.03)
    lo, hi = mesh.bounds
    q_obj = rng.uniform(lo - 0.02, hi + 0.02, (400, 3))
    q_obj = q_obj[np.abs(trimesh.proximity.signed_distance(mesh, q_obj)) > 0.008][:120]
    inside = mesh.contains(q_obj)
    assert inside.sum() >= 10 and (~inside).sum() >= 10
    free = q_obj @ T[:3, :3].T + T[:3, 3]
    fine = np.asarray(db45.fine_points)[o][np.asarray(db45.fine_mask)[o]]
    pc = fine[:50] @ T[:3, :3].T + T[:3, 3]
    obs = Observation(jnp.asarray(pc, jnp.float32), jnp.ones(50, bool), jnp.asarray(free, jnp.float32),
                      jnp.ones(len(free), bool))
    dc, _ = cKDTree(fine).query(fine[:50])
    dq, _ = cKDTree(fine).query(q_obj)
    got = {}
    for flag in (False, True):
        p = BRICPPFParams(free_inside=flag, inside_margin=0.004)
        got[flag] = float(jax.jit(lambda db, ob: contact_free_weight(db, p, o, jnp.asarray(T, jnp.float32),
                                                                     ob.contacts, ob.contact_mask, ob))(db45, obs))
        d = np.where(inside & flag & (dq > 0.004), 0.0, dq)
        e = np.where(d <= p.d_thresh, (p.d_thresh ** 2 - d ** 2) / p.d_thresh ** 2, 0.0)
        want = -np.mean(np.where(dc < p.d_outlier, (dc / p.d_outlier) ** 2, 1.0)) - p.lam * e.sum()
        assert got[flag] == pytest.approx(want, abs=0.01), (flag, got[flag], want)
    assert got[True] < got[False] - 0.1 * p.lam                  # the inside points now count


def test_wrist_correction_recovers_each_grasps_shift_against_a_numpy_oracle(db45, rng):
    """Three grasps' contacts on the sphere and the cuboid, each grasp shifted by its own wrist
    offset: wrist_corrected's shifts equal a NumPy MAP point-to-plane solve (cKDTree nearest
    points and their normals), undo the offsets to the point-to-plane linearisation's error,
    move the contacts back onto the surface, and cost κ Σ_g |t_g|² / C; under jit, vmap over
    hypotheses equals single calls, and grasp −1 is never moved."""
    from tactile_jax.estimation.likelihood import wrist_corrected
    s_pt, s_w = 0.0013, 0.005
    kappa = s_pt ** 2 / s_w ** 2
    f = jax.jit(lambda d, o, T, p, m, g: wrist_corrected(d.field, d.fine_points, d.fine_normals, o, T, p, m, g, s_pt, s_w))
    for name in ("sphere", "cuboid"):
        o = db45.names.index(name)
        fine, nrm = np.asarray(db45.fine_points[o]), np.asarray(db45.fine_normals[o])
        fine, nrm = fine[np.asarray(db45.fine_mask[o])], nrm[np.asarray(db45.fine_mask[o])]
        T = np.eye(4, dtype=np.float32)
        T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        T[:3, 3] = [0.1, -0.05, 0.02]
        sel = rng.choice(len(fine), 300, replace=False)
        grasp = np.r_[np.zeros(100), np.ones(100), np.full(90, 2), np.full(10, -1)].astype(np.int32)
        shift = np.array([[0.003, -0.002, 0.001], [-0.002, 0.002, 0.0], [0.0, 0.001, -0.003]])
        p_obj = fine[sel] + np.where(grasp[:, None] >= 0, shift[np.maximum(grasp, 0)], 0.0)
        p_world = (p_obj @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
        mask = np.ones(300, bool)
        mask[-15:-10] = False                                        # a few padded slots in grasp 2
        moved, cost = f(db45, o, jnp.asarray(T), jnp.asarray(p_world), jnp.asarray(mask), jnp.asarray(grasp))
        t = (np.asarray(moved) - p_world) @ T[:3, :3]                # the shifts, object frame
        # oracle: nearest fine point and normal, then each grasp's (Σ n nᵀ + κ I) t = Σ n (q − p)·n
        _, j = cKDTree(fine).query(p_obj)
        q, n = fine[j], nrm[j]
        r = np.sum((q - p_obj) * n, -1)
        want = np.zeros_like(p_obj)
        sq = 0.0
        for g in range(3):
            m = (grasp == g) & mask
            tg = np.linalg.solve(n[m].T @ n[m] + kappa * np.eye(3), n[m].T @ r[m])
            want[grasp == g] = tg
            sq += tg @ tg
            assert np.linalg.norm(tg + shift[g]) < 0.6e-3, (name, g)            # the offset undone
        np.testing.assert_allclose(t, want, atol=5e-5)
        assert np.abs(t[grasp == -1]).max() < 1e-6                    # only the frame round trip
        d = cKDTree(fine).query(p_obj + t)[0]
        assert np.median(d[(grasp >= 0) & mask]) < 0.5e-3 < np.median(cKDTree(fine).query(p_obj)[0])
        np.testing.assert_allclose(float(cost), kappa * sq / mask.sum(), rtol=1e-3)
        # vmap over two hypotheses equals single calls
        T2 = np.stack([T, np.eye(4, dtype=np.float32)])
        mv, cv = jax.jit(jax.vmap(lambda db, T_: wrist_corrected(db.field, db.fine_points, db.fine_normals, o, T_,
                                                                  jnp.asarray(p_world), jnp.asarray(mask),
                                                                  jnp.asarray(grasp), s_pt, s_w),
                                  (None, 0)))(db45, jnp.asarray(T2))
        for i in range(2):
            m1, c1 = f(db45, o, jnp.asarray(T2[i]), jnp.asarray(p_world), jnp.asarray(mask), jnp.asarray(grasp))
            np.testing.assert_allclose(np.asarray(mv[i]), np.asarray(m1), atol=1e-6)
            np.testing.assert_allclose(float(cv[i]), float(c1), rtol=1e-5, atol=1e-12)


def _icp_with_shifts_oracle(fine, nrm, T, p_world, grasp, kappa, iters, d_max=0.03):
    """NumPy Gauss-Newton on pose and per-grasp shifts together (cKDTree nearest points at the
    shifted points): each iteration one dense least-squares solve over the 6 + 3 G unknowns,
    Σ ((p + ω × p + v + t_g − q) · n)² + κ Σ_g |t_g|², its rows stacked explicitly."""
    tree = cKDTree(fine)
    gs = np.unique(grasp[grasp >= 0])
    t = np.zeros_like(p_world)
    for _ in range(iters):
        p = (p_world - T[:3, 3]) @ T[:3, :3]
        d, j = tree.query(p + t)
        q, n, keep = fine[j], nrm[j], d < d_max
        J = np.zeros((len(p), 6 + 3 * len(gs)))
        J[:, :3], J[:, 3:6] = np.cross(p, n), n
        for k, g in enumerate(gs):
            J[grasp == g, 6 + 3 * k:9 + 3 * k] = n[grasp == g]
        J, r = J[keep], np.sum((q - p) * n, -1)[keep]
        prior = np.sqrt(kappa) * np.eye(6 + 3 * len(gs))[6:]                # κ |t_g|² as rows
        sol = np.linalg.lstsq(np.vstack([J, prior]), np.r_[r, np.zeros(3 * len(gs))], rcond=None)[0]
        t = np.zeros_like(p)
        for k, g in enumerate(gs):
            t[grasp == g] = sol[6 + 3 * k:9 + 3 * k]
        D = _pose(Rotation.from_rotvec(sol[:3]).as_matrix(), sol[3:6])
        T = T @ np.linalg.inv(D)
    return T, t


def test_icp_fitting_wrist_offsets_matches_a_numpy_oracle_and_undoes_them(db45, rng):
    """The cuboid's contacts from three grasps, each shifted by its own wrist offset, the pose
    started 4 mm / 3° off: ICP with ``grasp`` follows a NumPy oracle of the joint least squares
    (pose within 0.3 mm and 0.2°), recovers the offsets' differences to within 1 mm, reaches the
    identifiable pose (the truth moved by the mean offset) and fits the patches to 0.5 mm RMS,
    which plain ICP cannot; under jit, vmap over starts equals single calls; asking for offsets
    without normals is refused."""
    o = db45.names.index("cuboid")
    m_ = np.asarray(db45.fine_mask[o])
    fine, nrm = np.asarray(db45.fine_points[o])[m_], np.asarray(db45.fine_normals[o])[m_]
    s_pt, s_w = 0.0013, 0.005
    kappa = s_pt ** 2 / s_w ** 2
    T_true = _pose(Rotation.from_rotvec(rng.normal(size=3)).as_matrix(), [0.1, -0.05, 0.02])
    sel = rng.choice(len(fine), 300, replace=False)
    grasp = np.r_[np.zeros(100), np.ones(100), np.full(100, 2)].astype(np.int32)
    shift = np.array([[0.004, -0.003, 0.002], [-0.003, 0.004, 0.0], [0.0, 0.002, -0.004]])
    p_obj = fine[sel] + shift[grasp]
    p_world = (p_obj @ T_true[:3, :3].T + T_true[:3, 3]).astype(np.float32)
    delta = _pose(Rotation.from_rotvec(np.radians(3) * np.array([0.6, -0.8, 0.0])).as_matrix(), [0.004, 0.0, -0.002])
    T0 = (T_true @ delta).astype(np.float32)
    mask = jnp.ones(300, bool)
    iters = 15
    # three programs: with the offsets (single and vmapped over starts) and without them; the
    # database is an argument, not constants folded into each program (minutes of compile)
    geo = (db45.field, db45.fine_points, db45.fine_normals)
    one = lambda geo, T, g: icp(geo[0], geo[1], o, T, jnp.asarray(p_world), mask, geo[2],
                                max_iter=iters, tol=0.0, grasp=g, kappa=kappa)
    run = jax.jit(one)
    T_w, info_w = run(geo, jnp.asarray(T0), jnp.asarray(grasp))
    T_w = np.asarray(T_w)
    T_o, t_o = _icp_with_shifts_oracle(fine, nrm, T0.astype(np.float64), p_world.astype(np.float64), grasp, kappa, iters)
    step = np.linalg.inv(T_o) @ T_w
    assert np.linalg.norm(step[:3, 3]) < 0.3e-3 and np.degrees(Rotation.from_matrix(step[:3, :3]).magnitude()) < 0.2
    # the recovered offsets: each grasp's shift plus the common pose error, so compare differences
    for g in range(3):
        tg = t_o[grasp == g][0]
        assert np.linalg.norm((tg - t_o[grasp == 0][0]) + (shift[g] - shift[0])) < 1e-3, g
    # A shift common to all grasps is the pose's translation (the prior leaves it to the pose):
    # the pose to recover is the truth moved by the grasps' mean shift. ICP with the offsets
    # reaches it and fits the patches to their noise; plain ICP cannot fit mutually shifted patches.
    T_ref = T_true @ _pose(np.eye(3), shift.mean(0))
    add = lambda T: np.linalg.norm((fine @ T[:3, :3].T + T[:3, 3]) - (fine @ T_ref[:3, :3].T + T_ref[:3, 3]), axis=1).mean()
    T_plain, info_p = jax.jit(lambda geo, T: icp(geo[0], geo[1], o, T, jnp.asarray(p_world), mask,
                                                 geo[2], max_iter=iters, tol=0.0))(geo, jnp.asarray(T0))
    print(f"\nADD to the identifiable pose: {add(T_w) * 1e3:.2f} mm with offsets, {add(np.asarray(T_plain)) * 1e3:.2f} "
          f"without; RMS {float(info_w.rms) * 1e3:.2f} / {float(info_p.rms) * 1e3:.2f} mm")
    assert add(T_w) < 0.3e-3 and float(info_w.rms) < 0.5e-3 < 2 * 0.5e-3 < float(info_p.rms)
    # vmap over two starts equals single calls
    T2 = np.stack([T0, T_true.astype(np.float32)])
    Tv = np.asarray(jax.jit(jax.vmap(lambda geo, T: one(geo, T, jnp.asarray(grasp))[0], (None, 0)))(geo, jnp.asarray(T2)))
    np.testing.assert_allclose(Tv[0], T_w, atol=1e-5)
    np.testing.assert_allclose(Tv[1], np.asarray(run(geo, jnp.asarray(T2[1]), jnp.asarray(grasp))[0]), atol=1e-5)
    with pytest.raises(ValueError, match="fine_normals and kappa"):
        icp(db45.field, db45.fine_points, o, jnp.asarray(T0), jnp.asarray(p_world), mask, grasp=jnp.asarray(grasp))


def test_surfel_contacts_sharpen_eq6_at_the_true_pose_against_a_numpy_oracle(db45, rng):
    """log_contact_likelihood with ``surfel``: eq. 6 on the disk distances (a NumPy oracle with
    cKDTree's nearest point), and sharper than on the field: contacts sampled on the true mesh
    fit the true pose better, and a 3 mm shift along the surface normal costs more relative to it."""
    import trimesh
    from tactile_jax.geometry import field_distance

    i = db45.names.index("cuboid")
    mesh = db45.mesh(i)
    on, _ = trimesh.sample.sample_surface(mesh, 200, seed=3)
    T = _pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.05)
    world = on @ T[:3, :3].T + T[:3, 3]
    mask = jnp.ones(200, bool)
    surfel = (db45.fine_points, db45.fine_normals, 0.001)
    args = (db45.field, jnp.int32(i), jnp.asarray(T, jnp.float32), jnp.asarray(world, jnp.float32), mask, 0.2)
    ll = jax.jit(lambda f, o, T_, p, m, d, s: log_contact_likelihood(f, o, T_, p, m, d, s))
    got = float(ll(*args, surfel))
    # the oracle: the same disks, at cKDTree's exact nearest stored point
    m = np.asarray(db45.fine_mask[i])
    fp, fn = np.asarray(db45.fine_points[i])[m], np.asarray(db45.fine_normals[i])[m]
    _, j = cKDTree(fp).query(on)
    delta = on - fp[j]
    dn = (delta * fn[j]).sum(1)
    t = np.sqrt(np.maximum((delta * delta).sum(1) - dn ** 2, 0.0))
    disk = np.sqrt(dn ** 2 + np.maximum(t - 0.001, 0.0) ** 2)
    d_field = np.asarray(jax.vmap(lambda p: field_distance(db45.field, p, i))(jnp.asarray(on, jnp.float32)))
    want = -np.mean(np.minimum(disk, d_field) ** 2) / 0.2 ** 2
    assert got == pytest.approx(want, rel=0.05, abs=1e-9)
    plain = float(ll(*args, None))
    assert -got < 0.2 * -plain                                   # the true surface fits far better
    shift = np.eye(4)
    shift[2, 3] = 0.003
    args_s = args[:2] + (jnp.asarray(T @ shift, jnp.float32),) + args[3:]
    # eq. 6 of a 3 mm error against the truth's: a larger ratio once the floor is gone
    assert float(ll(*args_s, surfel)) / got > 3 * float(ll(*args_s, None)) / plain
