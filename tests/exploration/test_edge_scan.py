"""The part database (§5.2): scanned by edge following with cone jumps, parts around edges."""

import dataclasses
import functools
import types

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import jax
import jax.numpy as jnp

import tactile_jax as tj
from tactile_jax.exploration import FollowParams, PartScanParams, finish_jump, scan_by_edges
from tactile_jax.geometry.se3 import inverse
from tactile_jax.objects import assemble_part_database, parts_from_scan, read_part_database, write_part_database

from ..programs import RUN_BOUND

NAMES = ("cube_6cm", "l_bracket")
# the paper's scan rule (a jump as soon as no open end is left, the widest cone itself) on the
# run's 2,048 edge points: these tests check the scan's geometry and the parts step on one fixed
# 40-step scan; the face sweeps and drawn ties of the default have their own tests below, and the
# figure tests run the defaults
PARAMS = PartScanParams(n_steps=40, max_sweeps=0, jump_tie=0.0, follow=FollowParams())


def _sharp_edge_points(mesh, angle=np.radians(30), step=0.001):
    """Points every millimetre along the mesh's sharp edges (dihedral angle above 30°)."""
    e = mesh.face_adjacency_edges[mesh.face_adjacency_angles > angle]
    out = []
    for a, b in mesh.vertices[e]:
        n = max(2, int(np.linalg.norm(b - a) / step))
        out.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    return np.concatenate(out)


@pytest.fixture(scope="module")
def scanned(db45, true45):
    ids = jnp.asarray([db45.index(n) for n in NAMES], jnp.int32)
    # the geometry is an argument, not a constant folded into the program
    run = jax.jit(jax.vmap(lambda w, k, o: scan_by_edges(k, w, o, tj.GROUND, PARAMS), in_axes=(None, 0, 0)),
                  compiler_options=RUN_BOUND)
    st, info = run(true45, jax.vmap(lambda i: jax.random.fold_in(jax.random.key(0), i))(ids), ids)
    return ids, st, info


def test_scan_edge_points_lie_on_sharp_edges(db45, scanned):
    ids, st, info = scanned
    for b, name in enumerate(NAMES):
        lab = np.asarray(st.edges.label[b])
        pts = np.asarray(st.edges.points[b])[lab >= 0]
        assert len(pts) > 100, (name, len(pts))
        d, _ = cKDTree(_sharp_edge_points(db45.mesh(int(ids[b])))).query(pts)
        # half a sensel pitch plus the arm's noise for most points; a tail comes from presses
        # that land tilted across an edge after a cone jump (cube: 95 % within 3.1 mm, max 4.1 mm)
        assert np.median(d) < 0.0015 and np.quantile(d, 0.9) < 0.0025 and d.max() < 0.005, (
            name, np.quantile(d, [0.5, 0.9, 1.0]))
        assert bool(info.contact[b].mean() > 0.9)
        assert int(st.n_jumps[b]) >= 1                   # the cone jumps happened
        assert np.isfinite(pts).all()


def test_parts_and_part_database(db45, scanned, tmp_path):
    ids, st, _ = scanned
    parts = []
    for b in range(len(NAMES)):
        o = int(ids[b])
        found = parts_from_scan(np.asarray(st.edges.points[b]), np.asarray(st.edges.label[b]),
                                db45.fine_cloud(o), db45.coarse_cloud(o), o, PARAMS)
        assert len(found) >= 1
        for q in found:
            # the part's surface points are the object's fine points near its edge (cKDTree oracle)
            d, _ = cKDTree(q.edge_points).query(db45.fine_cloud(o))
            np.testing.assert_array_equal(q.fine_idx, np.nonzero(d <= PARAMS.surface_radius)[0])
        parts += found
    pdb = assemble_part_database(db45, parts)
    assert pdb.n_parts == len(parts)
    assert sum(pdb.parts_per_object().values()) == len(parts)
    for k, q in enumerate(parts):
        # the stored cloud is the object's subset in the part frame: T_obj_part maps it back
        T = np.asarray(pdb.T_obj_part[k], float)
        fine_part = np.asarray(pdb.parts.fine_cloud(k))
        back = fine_part @ T[:3, :3].T + T[:3, 3]
        np.testing.assert_allclose(back, db45.fine_cloud(q.obj)[q.fine_idx], atol=1e-5)
        # the part frame sits at the part's centroid
        np.testing.assert_allclose(fine_part.mean(0), 0.0, atol=1e-5)
    assert int(pdb.parts.feat_matrix.shape[0]) == sum(len(q.coarse_idx) for q in parts)
    # as built, every part is its own class with evidence 1 (the fit matrix sets them), and the
    # cache reads back what it wrote, with the same defaults
    np.testing.assert_array_equal(np.asarray(pdb.part_class), np.arange(len(parts)))
    np.testing.assert_array_equal(np.asarray(pdb.evidence), 1.0)
    write_part_database(tmp_path, "k", pdb, {"n": 1})
    back, rep = read_part_database(tmp_path, "k", db45)
    assert rep == {"n": 1} and back.parts.names == pdb.parts.names
    for name in ("part_object", "T_obj_part", "n_points", "part_class", "evidence"):
        np.testing.assert_array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(pdb, name)), err_msg=name)


def test_scanned_cube_edges_split_at_corners(db45, scanned):
    """The cube's scan joins its edges into one label; split at corners, each segment runs
    along one of the cube's edges (its points within 5 mm of one edge line) and the parts are
    several, each smaller than the whole edge set."""
    from tactile_jax.sensing import split_at_corners
    ids, st, _ = scanned
    b = NAMES.index("cube_6cm")
    seg = np.asarray(jax.jit(split_at_corners)(st.edges.points[b], st.edges.label[b]))
    pts = np.asarray(st.edges.points[b])
    lab = np.asarray(st.edges.label[b])
    assert len(np.unique(lab[lab >= 0])) <= 2                  # what edge following merged
    segs = np.unique(seg[seg >= 0])
    assert len(segs) >= 3, len(segs)
    m = db45.mesh(int(ids[b]))
    half = 0.5 * float(np.max(m.extents))
    centre = m.bounds.mean(0)
    for s in segs:
        q = pts[seg == s] - centre
        # an edge of an axis-aligned cube: two coordinates sit at ±half, one varies
        at_face = np.abs(np.abs(q) - half) < 0.005
        assert (at_face.sum(1) >= 2).mean() > 0.9, s
        axis = np.argmin(at_face.mean(0))
        others = [k for k in range(3) if k != axis]
        signs = np.sign(q[:, others])
        assert (signs == signs[0]).all(1).mean() > 0.9          # one edge, not two
    parts = parts_from_scan(pts, seg, db45.fine_cloud(int(ids[b])), db45.coarse_cloud(int(ids[b])),
                            int(ids[b]), PARAMS)
    whole = parts_from_scan(pts, lab, db45.fine_cloud(int(ids[b])), db45.coarse_cloud(int(ids[b])),
                            int(ids[b]), PARAMS)
    assert len(parts) > len(whole)
    assert max(len(q.fine_idx) for q in parts) < max(len(q.fine_idx) for q in whole)


# ---- recognition by parts on the scanned clouds ----------------------------------------------

from tactile_jax.estimation.part_recognition import (PartRecognitionParams, init_slots, parts_step,
                                                     segment_regions)
from tactile_jax.estimation.part_fitting import PartFittingParams
from tactile_jax.sensing.fusion import ContactCloud

SMALL_REC = PartRecognitionParams(
    n_regions=3,
    bricppf=tj.BRICPPFParams(n_particles=24, ransac=tj.RansacParams(n_triplets=6, n_registrations=60,
                                                                    w_prune=300, cloud_points=512),
                             eval_contacts=256),
    fitting=PartFittingParams(n_init=20, t_matches=8, n_rounds=6, q_tries=8, k_tries=16))


@pytest.fixture(scope="module")
def part_db(db45, scanned):
    ids, st, _ = scanned
    parts = []
    for b in range(len(NAMES)):
        o = int(ids[b])
        parts += parts_from_scan(np.asarray(st.edges.points[b]), np.asarray(st.edges.label[b]),
                                 db45.fine_cloud(o), db45.coarse_cloud(o), o, PARAMS)
    return assemble_part_database(db45, parts)


def test_segment_regions_against_ckdtree(scanned):
    _, st, _ = scanned
    e, lab = st.edges.points[1], st.edges.label[1]
    c, cm = st.cloud.points[1], st.cloud.mask[1]
    labels, masks = jax.jit(lambda *a: segment_regions(*a, SMALL_REC, PARAMS.follow.max_labels))(e, lab, c, cm)
    lab_np, e_np, c_np, cm_np = (np.asarray(x) for x in (lab, e, c, cm))
    u, n = np.unique(lab_np[lab_np >= 0], return_counts=True)
    assert int(labels[0]) == u[np.argmax(n)]                     # the largest edge first
    for g, l in enumerate(np.asarray(labels)):
        if l < 0:
            assert not np.asarray(masks[g]).any()
            continue
        d, _ = cKDTree(e_np[lab_np == l]).query(c_np)
        np.testing.assert_array_equal(np.asarray(masks[g]), (d < SMALL_REC.region_radius) & cm_np)


@pytest.mark.slow      # two parts-step programs, 68 s of make test's 15 minutes (the whole parts run stays there): make test-slow
def test_parts_step_recognises_the_scanned_object(db45, scanned, part_db):
    """The L-bracket's own scan clouds (object at the origin) matched against the parts of the
    cube and the L-bracket: part fitting names the L-bracket, nothing is NaN, and the slots keep
    their particles when the labels stay."""
    ids, st, _ = scanned
    b = 1
    args = (st.edges.points[b], st.edges.label[b], st.cloud.points[b], st.cloud.mask[b])
    f = jax.jit(lambda pdb, rec, k, s, *a: parts_step(k, s, *a, pdb.parts, pdb.part_object, pdb.T_obj_part,
                                                      rec, PARAMS.follow.max_labels))
    slots, info = f(part_db, SMALL_REC, jax.random.key(0), init_slots(SMALL_REC, part_db.part_object.shape[0]), *args)
    slots2, info2 = f(part_db, SMALL_REC, jax.random.key(1), slots, *args)
    for x in (info, info2):
        assert all(np.isfinite(np.asarray(v, float)).all() for v in (x.T_world_obj, x.weight, x.overlap))
    assert bool(info.region_valid.any())
    np.testing.assert_array_equal(np.asarray(slots2.label), np.asarray(slots.label))
    assert int(info2.obj) == int(ids[b]), (int(info2.obj), np.asarray(info2.top_parts))
    # the recognised object's pose is the origin, where it was scanned
    assert np.linalg.norm(np.asarray(info2.T_world_obj)[:3, 3]) < 0.01
    # the balanced draws (fitting.balance, traced: the same program) still name it
    n_prog = f._cache_size()
    bal = dataclasses.replace(SMALL_REC, fitting=dataclasses.replace(SMALL_REC.fitting, balance=1.0))
    _, info_b = f(part_db, bal, jax.random.key(1), slots, *args)
    assert f._cache_size() == n_prog
    assert int(info_b.obj) == int(ids[b]), (int(info_b.obj), np.asarray(info_b.top_parts))
    # without the part memory the particles are ranked and the memory stays empty
    no_mem = dataclasses.replace(SMALL_REC, part_memory=False)
    s0 = init_slots(no_mem, part_db.part_object.shape[0])
    slots_n, info_n = f(part_db, no_mem, jax.random.key(0), s0, *args)    # part_memory is static: a new program
    assert not bool(slots_n.part_seen.any())
    assert np.isfinite(np.asarray(info_n.T_world_obj)).all()
    live = np.asarray(info_n.top_parts[0])
    assert set(live[live >= 0]) <= set(np.asarray(slots_n.particles.obj[0]).tolist())


def test_parts_run_is_finite_and_vmap_equals_single_runs(db45, true45, part_db):
    """Whole edge-following runs with recognition by parts (tiny settings): finite per-step
    outputs, answers among the database's objects, and a run's outcome independent of its batch:
    run 1 of a batch gives the same answers when run 0 beside it is another run (a second call
    of the one compiled program, where a single-run check would compile a second whole run)."""
    cfg = tj.PartsRunConfig(n_steps=4, scan=PARAMS, recognition=SMALL_REC)
    o = jnp.int32(db45.index("l_bracket"))
    T = jnp.asarray(tj.true_poses(0, int(o), 3, 0.05))
    keys = jnp.stack([jax.random.key(3), jax.random.key(4), jax.random.key(5)])
    run = lambda pdb, w, c, k, T_: tj.simulate_parts_run(k, pdb, w, tj.GROUND, o, T_, c)
    batch = jax.jit(jax.vmap(run, in_axes=(None, None, None, 0, 0)), compiler_options=RUN_BOUND)
    # with exploration.finish_part on (traced: the figure tests of make test-slow run it off in
    # the same kind of program), so that its jumps run here without a third whole-run call
    cfg = dataclasses.replace(cfg, finish_part=True)
    rb = batch(part_db, true45, cfg, keys[:2], T[:2])
    other = batch(part_db, true45, cfg, keys[jnp.array([2, 1])], T[jnp.array([2, 1])])   # run 0 replaced
    assert batch._cache_size() == 1
    r1 = jax.tree.map(lambda a: a[1], other)
    for name in ("T_world_obj", "score", "explored"):
        assert np.isfinite(np.asarray(getattr(rb, name), float)).all(), name
    assert set(np.asarray(rb.obj).ravel()) <= {-1} | set(np.asarray(part_db.part_object).tolist())
    assert bool(rb.contact.all())
    assert ((np.asarray(rb.explored) >= 0) & (np.asarray(rb.explored) <= 1)).all()
    # a part placed at its true pose is a correct part: placed implies the paper's top-5 hit
    assert not (np.asarray(rb.part_top5_placed) & ~np.asarray(rb.part_top5)).any()
    assert (np.asarray(rb.cloud_size[:, -1]) > np.asarray(rb.cloud_size[:, 0])).all()   # the cloud grows
    np.testing.assert_array_equal(np.asarray(rb.obj[1]), np.asarray(r1.obj))
    np.testing.assert_array_equal(np.asarray(rb.part_top5[1]), np.asarray(r1.part_top5))
    np.testing.assert_allclose(np.asarray(rb.explored[1]), np.asarray(r1.explored), atol=1e-6)


def test_parts_run_refuses_verification_without_the_objects_database(db45, true45, part_db):
    """Before any work: ``recognition.verify`` needs the whole objects' database, and one of
    another object count than the simulator's is refused, naming both counts."""
    rec = dataclasses.replace(SMALL_REC, verify=True)
    cfg = tj.PartsRunConfig(n_steps=1, scan=PARAMS, recognition=rec)
    o, T = jnp.int32(db45.index("l_bracket")), jnp.eye(4)
    with pytest.raises(ValueError, match=r"recognition\.verify needs the whole objects' database"):
        tj.simulate_parts_run(jax.random.key(0), part_db, true45, tj.GROUND, o, T, cfg)
    # the count is checked before anything of the database is read: a stand-in of one object fewer
    fewer = types.SimpleNamespace(n_objects=db45.n_objects - 1)
    with pytest.raises(ValueError, match=rf"object_db has {db45.n_objects - 1} objects, the simulator's geometry "
                                         rf"{db45.n_objects}"):
        tj.simulate_parts_run(jax.random.key(0), part_db, true45, tj.GROUND, o, T, cfg, object_db=fewer)


def _eq6_numpy(part_fine: np.ndarray, T_world_part: np.ndarray, pts: np.ndarray, d_outlier: float) -> float:
    """Eq. 5-6 by cKDTree: −mean((d / d_outlier)², capped at 1) of world points against a part."""
    p_part = (pts - T_world_part[:3, 3]) @ T_world_part[:3, :3]
    d, _ = cKDTree(part_fine).query(p_part)
    return -float(np.mean(np.where(d < d_outlier, (d / d_outlier) ** 2, 1.0)))


def test_part_memory_keeps_each_parts_best_pose(part_db, scanned):
    """update_part_memory against a NumPy/cKDTree oracle: for every part it keeps the best of its
    stored pose, its best particle and its best Batch RANSAC hypothesis (each picked by its own
    score), by eq. 6 on the region's points; a part never proposed stays unseen at −inf; vmap
    over slots equals single calls."""
    from tactile_jax.estimation.batch_ransac import Hypotheses
    from tactile_jax.estimation.part_recognition import update_part_memory
    _, st, _ = scanned
    b = 1                                                     # the L-bracket, scanned at the origin
    contacts, cmask = st.cloud.points[b], st.cloud.mask[b]
    P = int(part_db.part_object.shape[0])
    params = dataclasses.replace(SMALL_REC, bricppf=dataclasses.replace(SMALL_REC.bricppf,
                                                                         eval_contacts=contacts.shape[0]))
    T_true = np.asarray(part_db.T_obj_part)                   # the object sits at the origin

    def moved(T, dx):
        T = T.copy()
        T[:3, 3] += dx
        return T

    off = np.array([0.03, 0.0, 0.0])
    assert P >= 2
    # memory: every part stored 3 cm off its true pose, the last part never seen
    mem_T = np.stack([moved(T_true[p], off) for p in range(P)])
    mem_seen = np.arange(P) < P - 1
    # particles of part 0: the true pose with a low own score, 3 cm the other way with a higher
    # one (so that one is the part's representative); one dead particle
    obj = [0, 0, 0]
    Ts = [T_true[0], moved(T_true[0], -off), T_true[0]]
    sc = [-0.5, -0.2, -np.inf]
    particles = tj.ParticleState(jnp.asarray(obj, jnp.int32), jnp.asarray(np.stack(Ts), jnp.float32),
                                 jnp.full(len(obj), -np.log(len(obj))), jnp.asarray(sc, jnp.float32))
    # hypotheses: part 0 at its true pose (the higher log_w) and 3 cm off; the last part 1 cm off;
    # one invalid
    h_obj = [0, 0, P - 1, P - 1]
    h_T = [T_true[0], moved(T_true[0], off), moved(T_true[P - 1], off / 3), T_true[P - 1]]
    h_w = [-0.3, -0.8, -0.5, -np.inf]
    hyps = Hypotheses(jnp.asarray(h_obj, jnp.int32), jnp.asarray(np.stack(h_T), jnp.float32),
                      jnp.asarray(h_w, jnp.float32))
    f = jax.jit(lambda k, T_, s_, p_, h_: update_part_memory(k, T_, s_, p_, h_, contacts, cmask, part_db.parts,
                                                             params))
    T_out, seen_out, s_out = f(jax.random.key(0), jnp.asarray(mem_T, jnp.float32), jnp.asarray(mem_seen),
                               particles, hyps)

    pts = np.asarray(contacts)[np.asarray(cmask)]
    d_out = params.bricppf.d_outlier
    fine = [np.asarray(part_db.parts.fine_points[p])[np.asarray(part_db.parts.fine_mask[p])] for p in range(P)]
    for p in range(P):
        cands = [mem_T[p]] if mem_seen[p] else []
        idx = [j for j in range(len(obj)) if obj[j] == p and np.isfinite(sc[j])]
        if idx:
            cands.append(Ts[max(idx, key=lambda j: sc[j])])
        hidx = [j for j in range(len(h_obj)) if h_obj[j] == p and np.isfinite(h_w[j])]
        if hidx:
            cands.append(h_T[max(hidx, key=lambda j: h_w[j])])
        if not cands:
            assert not bool(seen_out[p]) and np.isneginf(float(s_out[p]))
            continue
        s = [_eq6_numpy(fine[p], T, pts, d_out) for T in cands]
        assert bool(seen_out[p])
        np.testing.assert_allclose(float(s_out[p]), max(s), atol=2e-4)
        np.testing.assert_allclose(np.asarray(T_out[p]), cands[int(np.argmax(s))], atol=1e-6)
    # part 0 takes its true hypothesis over the stored and the particle's 3 cm errors; the unseen
    # part takes its only (valid) hypothesis
    np.testing.assert_allclose(np.asarray(T_out[0]), T_true[0], atol=1e-6)
    assert bool(seen_out[P - 1])
    np.testing.assert_allclose(np.asarray(T_out[P - 1]), h_T[2], atol=1e-6)
    # vmap over slots equals single calls
    two = lambda a: jnp.stack([a, a])
    keys = jnp.stack([jax.random.key(0), jax.random.key(0)])
    Tb, seenb, sb = jax.jit(jax.vmap(lambda k, T_, s_, p_, h_: update_part_memory(
        k, T_, s_, p_, h_, contacts, cmask, part_db.parts, params)))(
        keys, two(jnp.asarray(mem_T, jnp.float32)), two(jnp.asarray(mem_seen)), jax.tree.map(two, particles),
        jax.tree.map(two, hyps))
    np.testing.assert_allclose(np.asarray(sb[1]), np.asarray(s_out), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(seenb[0]), np.asarray(seen_out))
    np.testing.assert_allclose(np.asarray(Tb[1]), np.asarray(T_out), atol=1e-6)


def test_finish_jump_aims_at_the_part_point_farthest_from_the_contacts(rng):
    """finish_jump against cKDTree: the masked part point farthest from every contact, the pad
    half s_obj_max out from it along the line from the part's object centre, facing it; nothing
    to finish when the contacts cover the part or there are none; vmap equals single calls."""
    g = np.stack(np.meshgrid(np.linspace(0, 0.05, 10), np.linspace(0, 0.03, 10)), -1).reshape(-1, 2)
    pts = np.zeros((128, 3), np.float32)
    pts[:100, :2] = g
    pmask = np.arange(128) < 100
    T_wp = np.eye(4, dtype=np.float32)
    T_wp[:3, :3], T_wp[:3, 3] = Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.05
    T_op = np.eye(4, dtype=np.float32)
    T_op[:3, 3] = [0.02, 0.01, 0.04]                        # T_obj_part: the part sits off its object's centre
    world = pts[:100] @ T_wp[:3, :3].T + T_wp[:3, 3]
    clouds = []
    for covered in (g[:, 0] < 0.025, np.ones(100, bool), np.zeros(100, bool)):
        c = np.zeros((256, 3), np.float32)
        c[:covered.sum()] = world[covered] + rng.normal(size=(covered.sum(), 3)) * 1e-4
        clouds.append(ContactCloud(jnp.asarray(c), jnp.asarray((np.arange(256) < covered.sum()).astype(np.float32)),
                                   jnp.array(False)))
    T_po = inverse(jnp.asarray(T_op))
    heading = jnp.asarray([1.0, 0.0, 0.0])
    f = jax.jit(lambda cl: finish_jump(cl, jnp.asarray(pts), jnp.asarray(pmask), jnp.asarray(T_wp), T_po,
                                       0.01, 0.08, heading))
    use, R, t = f(clouds[0])
    half = clouds[0].points[:int(clouds[0].mask.sum())]
    d, _ = cKDTree(np.asarray(half)).query(world)
    centre = (T_wp @ np.linalg.inv(T_op))[:3, 3]                # T_world_obj = T_world_part T_part_obj
    out = (world - centre) / np.linalg.norm(world - centre, axis=1, keepdims=True)
    # the far column of the grid ties up to the contacts' 0.1 mm noise: any of the farthest
    far = np.flatnonzero(d >= d.max() - 5e-4)
    k = far[np.argmin(np.linalg.norm(world[far] + 0.04 * out[far] - np.asarray(t), axis=1))]
    assert bool(use) and d[k] > 0.01 and len(far) < 20
    np.testing.assert_allclose(np.asarray(t), world[k] + 0.04 * out[k], atol=1e-5)
    np.testing.assert_allclose(np.asarray(R)[:, 2], -out[k], atol=1e-5)
    np.testing.assert_allclose(np.asarray(R).T @ np.asarray(R), np.eye(3), atol=1e-5)
    assert not bool(f(clouds[1])[0]) and not bool(f(clouds[2])[0])      # covered / no contacts
    batch = jax.vmap(f)(jax.tree.map(lambda *a: jnp.stack(a), *clouds))
    for i, cl in enumerate(clouds):
        for a, b in zip(batch, f(cl)):
            np.testing.assert_allclose(np.asarray(a[i]), np.asarray(b), atol=1e-6)
    assert np.isfinite(np.asarray(batch[1])).all() and np.isfinite(np.asarray(batch[2])).all()


def test_disagreement_jump_aims_where_the_two_best_objects_differ_most(db45, rng):
    """disagreement_jump against cKDTree on the database's fine clouds: a 6 cm cube (best) and an
    8 cm cube (second) at one pose differ most near the big cube's corners (√3 cm at a corner); with the top
    half covered by contacts, the press goes to a bottom corner, half s_obj_max out from it
    along the line from the centre, facing it. Nothing to do with one hypothesis, a threshold
    above the largest difference, or every point explored; vmap equals single calls."""
    from tactile_jax.exploration import disagreement_jump
    a, b = db45.index("cube_6cm"), db45.index("cube_8cm")
    O = db45.n_objects
    T = np.eye(4, dtype=np.float32)
    T[:3, :3], T[:3, 3] = Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3) * 0.05
    Ts = np.tile(np.eye(4, dtype=np.float32), (O, 1, 1))
    Ts[a] = Ts[b] = T
    score = np.full(O, -np.inf, np.float32)
    score[a], score[b] = -1e-4, -2e-4

    def world(o, which):
        m = np.asarray(getattr(db45, which + "_mask")[o])
        return np.asarray(getattr(db45, which + "_points")[o])[m] @ T[:3, :3].T + T[:3, 3]

    pa, pb = world(a, "coarse"), world(b, "coarse")
    pts = np.concatenate([pa, pb])
    d = np.concatenate([cKDTree(world(b, "fine")).query(pa)[0], cKDTree(world(a, "fine")).query(pb)[0]])
    z_obj = (pts - T[:3, 3]) @ T[:3, :3][:, 2]
    clouds = []
    for covered in (pb[(pb - T[:3, 3]) @ T[:3, :3][:, 2] > 0], pts, pts[:0]):
        c = np.zeros((4096, 3), np.float32)
        c[:len(covered)] = covered
        clouds.append(ContactCloud(jnp.asarray(c), jnp.asarray((np.arange(4096) < len(covered)).astype(np.float32)),
                                   jnp.array(False)))
    heading = jnp.asarray([1.0, 0.0, 0.0])
    # the database an argument, not constants folded into the program
    f = jax.jit(lambda db, sc, cl, thr: disagreement_jump(sc, jnp.asarray(Ts), db.coarse_points, db.coarse_mask,
                                                          db.field, cl, 0.015, thr, 0.2, heading))
    f = functools.partial(f, db45)
    use, R, t = f(jnp.asarray(score), clouds[0], 0.005)
    free = cKDTree(np.asarray(clouds[0].points[:int(clouds[0].mask.sum())])).query(pts)[0] > 0.015
    out = (pts - T[:3, 3]) / np.linalg.norm(pts - T[:3, 3], axis=1, keepdims=True)
    k = np.argmin(np.linalg.norm(pts + 0.1 * out - np.asarray(t), axis=1))
    assert bool(use) and free[k] and z_obj[k] < -0.03
    assert 0.014 < d[free].max() <= np.sqrt(3) * 0.01 and d[k] > d[free].max() - 1.5e-3   # near a corner
    np.testing.assert_allclose(np.asarray(t), pts[k] + 0.1 * out[k], atol=1e-5)
    np.testing.assert_allclose(np.asarray(R)[:, 2], -out[k], atol=1e-5)
    np.testing.assert_allclose(np.asarray(R).T @ np.asarray(R), np.eye(3), atol=1e-5)
    one = score.copy()
    one[b] = -np.inf
    assert not bool(f(jnp.asarray(one), clouds[0], 0.005)[0])               # one hypothesis
    assert not bool(f(jnp.asarray(score), clouds[0], 0.025)[0])             # nowhere 2.5 cm apart
    assert not bool(f(jnp.asarray(score), clouds[1], 0.005)[0])             # all explored
    assert bool(f(jnp.asarray(score), clouds[2], 0.005)[0])                 # no contacts yet
    clouds_b = jax.tree.map(lambda *x: jnp.stack(x), *clouds)
    batch = jax.vmap(lambda cl: f(jnp.asarray(score), cl, 0.005))(clouds_b)
    for i, cl in enumerate(clouds):
        for x, y in zip(batch, f(jnp.asarray(score), cl, 0.005)):
            np.testing.assert_allclose(np.asarray(x[i]), np.asarray(y), atol=1e-6)


def test_sweep_instead_of_a_jump_after_a_face():
    from tactile_jax.exploration import init_follow, sweep_instead
    p = PartScanParams(max_sweeps=2, sweep_step=0.02)
    R = jnp.asarray(Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix(), jnp.float32)
    t = jnp.array([0.01, 0.02, 0.03])
    st = init_follow(R, t, p.follow)
    f = jax.jit(lambda j, c, e, n: sweep_instead(j, c, e, n, st, p))
    # a face (contact, no edge in the image): sweep along the pad's y axis, no jump
    st2, jump, n = f(True, True, False, jnp.int32(0))
    np.testing.assert_allclose(st2.t, np.asarray(t) + 0.02 * np.asarray(R)[:, 1], atol=1e-6)
    np.testing.assert_allclose(st2.R, R)
    assert not bool(jump) and int(n) == 1
    # the sweeps in a row are spent: jump
    st3, jump, n = f(True, True, False, jnp.int32(2))
    assert bool(jump) and int(n) == 0
    np.testing.assert_allclose(st3.t, t)
    # an edge in the image, no contact, or no jump due: unchanged
    for args in ((True, True, True), (True, False, False), (False, True, False)):
        st4, jump, n = f(*args, jnp.int32(1))
        assert bool(jump) == args[0] and int(n) == 0
        np.testing.assert_allclose(st4.t, t)
