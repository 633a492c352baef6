"""Part ambiguity (tactile_jax.analysis.congruence): which parts a part's surface also fits."""

from itertools import combinations

import numpy as np
import pytest
from scipy.spatial import cKDTree

import jax
import jax.numpy as jnp

import tactile_jax as tj
from tactile_jax.exploration import PartScanParams
from tactile_jax.objects import assemble_part_database, parts_from_scan

SCAN = PartScanParams()


def _line(a, b, n):
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


@pytest.fixture(scope="module")
def cube_parts(db45):
    """Four hand-made parts: two whole edges A, B of the 6 cm cube, the first half of A (C), and a
    4 cm arc on the sphere (S). Their edge points are exact, so the parts are exact too."""
    cube, sph = db45.index("cube_6cm"), db45.index("sphere")
    m = db45.mesh(cube)
    sharp = m.face_adjacency_edges[m.face_adjacency_angles > np.radians(30)]
    segs = [m.vertices[e] for e in sharp]
    assert len(segs) == 12
    a0, a1 = segs[0]
    # B: an edge parallel to A on the opposite side of the cube (a 180° turn maps one on the other)
    d = (a1 - a0) / np.linalg.norm(a1 - a0)
    b = next(s for s in segs[1:] if abs(np.dot((s[1] - s[0]) / np.linalg.norm(s[1] - s[0]), d)) > 0.99
             and np.linalg.norm(0.5 * (s[0] + s[1]) - 0.5 * (a0 + a1)) > 0.07)
    edges = [_line(a0, a1, 60), _line(b[0], b[1], 60), _line(a0, 0.5 * (a0 + a1), 30)]
    parts = [parts_from_scan(e, np.zeros(len(e), int), db45.fine_cloud(cube), db45.coarse_cloud(cube), cube, SCAN)[0]
             for e in edges]
    sf = db45.fine_cloud(sph)
    top = sf[np.argmax(sf[:, 2])]
    arc = top + np.linspace(-0.02, 0.02, 40)[:, None] * np.array([1.0, 0.0, 0.0])
    parts += parts_from_scan(arc, np.zeros(40, int), sf, db45.coarse_cloud(sph), sph, SCAN)
    return assemble_part_database(db45, parts), parts, (a0, a1), b


@pytest.fixture(scope="module")
def residuals(cube_parts):
    # more points than any part has: every point is used, so single calls can repeat it exactly
    return tj.analysis.part_fit_matrix(cube_parts[0], n_points=600, batch=8)


def _oracle_rms(p, q, d_clamp=0.01):
    d, _ = cKDTree(q).query(p)
    return float(np.sqrt(np.mean(np.minimum(d, d_clamp) ** 2)))


def test_congruent_edges_fit_each_other_as_the_true_symmetry_does(db45, cube_parts, residuals):
    pdb, parts, (a0, a1), b = cube_parts
    cube = db45.index("cube_6cm")
    fine = db45.fine_cloud(cube)
    A, B = fine[parts[0].fine_idx], fine[parts[1].fine_idx]
    # oracle: the cube's 180° turn about the axis through its centre parallel to the edges' plane
    # normal that maps edge A onto edge B, applied to A's points, distances to B's points (cKDTree)
    c = 0.5 * (0.5 * (a0 + a1) + 0.5 * (b[0] + b[1]))
    d = (a1 - a0) / np.linalg.norm(a1 - a0)
    u = 0.5 * (a0 + a1) - c
    axis = np.cross(d, u)
    axis /= np.linalg.norm(axis)
    Rz = 2 * np.outer(axis, axis) - np.eye(3)                # 180° about ``axis``
    A_on_B = (A - c) @ Rz.T + c
    assert _oracle_rms(A_on_B, B) < 0.5e-3                    # the turn maps A's points onto B's
    # the same residual as the matrix's (distance field of B, clamped RMS) at that true pose
    Tinv = np.linalg.inv(parts[1].T_obj_part)
    p_B = jnp.asarray(A_on_B @ Tinv[:3, :3].T + Tinv[:3, 3], jnp.float32)
    d = np.minimum(np.asarray(jax.vmap(lambda p: tj.geometry.field_distance(pdb.parts.field, p, 1))(p_B)), 0.01)
    at_truth = float(np.sqrt(np.mean(d * d)))
    assert at_truth < 1.5e-3                                  # the field's floor (interpolation)
    for r in (residuals[0, 1], residuals[1, 0]):
        assert r < at_truth + 0.2e-3, (r, at_truth)           # registration finds a fit as good
    assert residuals[0, 0] < 1.5e-3 and residuals[1, 1] < 1.5e-3


def test_a_short_edge_fits_a_long_one_but_not_the_reverse(residuals):
    assert residuals[2, 0] < 1.5e-3                          # half of A lies on A
    assert residuals[0, 2] > 3e-3                            # the other half of A has nothing to lie on


def test_a_sphere_patch_and_an_edge_do_not_fit(cube_parts, residuals):
    pdb, parts, *_ = cube_parts
    for i in range(3):
        assert residuals[i, 3] > 3e-3 and residuals[3, i] > 3e-3
    # oracle for the worst case: the edge at its own pose against the sphere patch placed as the
    # registration left it can only be worse than the best of every pose, so check a bound that
    # needs no pose: the patch's points are within 1 mm of a sphere, the edge's are not
    p = np.asarray(pdb.parts.fine_points[3])[np.asarray(pdb.parts.fine_mask[3])]
    assert np.std(np.linalg.norm(p - p.mean(0), axis=1)) < 0.01


def test_matrix_equals_single_calls_under_jit(cube_parts, residuals):
    pdb = cube_parts[0]
    d = pdb.parts
    sub, sub_m = tj.analysis.part_surface_subsets(pdb, n_points=600)
    f = jax.jit(lambda parts, i, j: tj.analysis.part_fit_residual(parts.field, parts.fine_points, parts.fine_normals,
                                                                  sub[i], sub_m[i], j))
    for i in range(4):
        for j in range(4):
            np.testing.assert_allclose(float(f(d, i, j)), residuals[i, j], atol=2e-5, rtol=1e-3, err_msg=f"{i}->{j}")
    assert np.isfinite(residuals).all()


def test_part_fit_returns_the_pose_that_takes_the_points_onto_the_part(db45):
    """part_fit's T_j_i takes i's points onto j, as its docstring says. The pitcher's own fine
    points moved by a known pose G that is not its own inverse (90° about x, then 5° about z,
    and 9 mm), registered onto the pitcher: T = G⁻¹ (a 180° turn, the only kind of pose a
    straight edge's registration gives, could not tell T from its inverse), and T · q lies on
    the pitcher (oracle: cKDTree distances to its fine cloud)."""
    o = db45.index("pitcher")
    fine = db45.fine_cloud(o)
    p = fine[np.linspace(0, len(fine) - 1, 200).astype(int)]
    c, s = np.cos(np.radians(5.0)), np.sin(np.radians(5.0))
    G = np.eye(4)
    G[:3, :3] = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    G[:3, 3] = [0.008, -0.004, 0.002]
    q = p @ G[:3, :3].T + G[:3, 3]
    fit = jax.jit(lambda d, q, j: tj.analysis.part_fit(d.field, d.fine_points, d.fine_normals, q,
                                                        jnp.ones(len(q), bool), j))
    r, T = (np.asarray(x, np.float64) for x in fit(db45, jnp.asarray(q, jnp.float32), o))
    G_inv = np.linalg.inv(G)
    angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3] @ G_inv[:3, :3].T) - 1) / 2, -1, 1)))
    assert angle < 1.0 and np.linalg.norm(T[:3, 3] - G_inv[:3, 3]) < 1e-3, (angle, T, G_inv)
    assert _oracle_rms(q @ T[:3, :3].T + T[:3, 3], fine) < 1e-3
    assert r < 2.5e-3                     # the residual reads the field: its floor (1.6 mm here), not 0


def test_tie_chance_against_enumeration():
    for n, r, k in [(10, 2, 5), (7, 3, 5), (6, 1, 5), (12, 0, 5), (4, 1, 5), (9, 4, 3)]:
        draws = list(combinations(range(n), min(k, n)))
        hit = np.mean([any(i < r for i in c) for c in draws])
        assert tj.analysis.tie_chance(n, r, k) == pytest.approx(hit, abs=1e-12), (n, r, k)


def test_part_ambiguity_counts():
    R = np.array([[0.0, 0.001, 0.001, 0.009],
                  [0.005, 0.0, 0.005, 0.009],
                  [0.001, 0.001, 0.0, 0.009],
                  [0.009, 0.009, 0.009, 0.0]])
    amb = tj.analysis.part_ambiguity(R, np.array([0, 0, 1, 2]), tol=0.002, k=1)
    np.testing.assert_array_equal(amb["same"], [2, 1, 1, 1])
    np.testing.assert_array_equal(amb["other"], [1, 0, 2, 0])
    np.testing.assert_allclose(amb["chance"], [2 / 3, 1.0, 1 / 3, 1.0])


def test_distinctiveness_and_classes_against_hand_counts():
    """Parts 0, 1 of object 0, 2 of object 1, 3 of object 2. Row p: where p's surface fits.
    Part 0 fits 1 (its own object) and 2 (object 1): 2 objects, e = 1/2. Part 1 fits nothing
    else: 1. Part 2 fits 0 and 1 (both object 0): 2 objects, 1/2. Part 3 fits 2 and 0: 3 objects."""
    R = np.array([[0.0, 0.001, 0.001, 0.009],
                  [0.005, 0.0, 0.005, 0.009],
                  [0.001, 0.001, 0.0, 0.009],
                  [0.0015, 0.009, 0.001, 0.0]])
    po = np.array([0, 0, 1, 2])
    np.testing.assert_allclose(tj.analysis.distinctiveness(R, po, tol=0.002), [1 / 2, 1, 1 / 2, 1 / 3], rtol=1e-6)
    # classes: 0 fits 1 but 1 does not fit 0 (a short edge on a long one): not merged; 0 and 2
    # fit each other both ways but are parts of different objects: not merged
    np.testing.assert_array_equal(tj.analysis.congruent_classes(R, po, tol=0.002), [0, 1, 2, 3])
    R2 = R.copy()
    R2[1, 0] = 0.001                                          # now 0 and 1 fit both ways
    np.testing.assert_array_equal(tj.analysis.congruent_classes(R2, po, tol=0.002), [0, 0, 2, 3])
    # mutual fits chain: 0~1 and 1~2 of one object make one class even if 0, 2 do not fit
    R3 = np.full((3, 3), 0.009)
    np.fill_diagonal(R3, 0.0)
    R3[0, 1] = R3[1, 0] = R3[1, 2] = R3[2, 1] = 0.001
    np.testing.assert_array_equal(tj.analysis.congruent_classes(R3, np.zeros(3, int), tol=0.002), [0, 0, 0])
    with pytest.raises(ValueError, match="residual"):
        tj.analysis.congruent_classes(R3, po)


@pytest.fixture(scope="module")
def cube_edges(db45):
    """The 6 cm cube's 12 edges as 12 parts (exact edge points from its mesh), their fit matrix
    and registrations."""
    cube = db45.index("cube_6cm")
    m = db45.mesh(cube)
    segs = [m.vertices[e] for e in m.face_adjacency_edges[m.face_adjacency_angles > np.radians(30)]]
    assert len(segs) == 12
    parts = [parts_from_scan(_line(a, b, 60), np.zeros(60, int), db45.fine_cloud(cube), db45.coarse_cloud(cube),
                             cube, SCAN)[0] for a, b in segs]
    pdb = assemble_part_database(db45, parts)
    R, T = tj.analysis.part_fit_matrix(pdb, n_points=160, batch=144, poses=True)
    return pdb, parts, segs, R, T


def test_a_cubes_twelve_edges_merge_into_one_class_with_twelve_placements(db45, cube_edges):
    pdb, parts, segs, R, T = cube_edges
    out, placements = tj.analysis.with_part_statistics(pdb, R, T)
    pc = np.asarray(out.part_class)
    assert len(set(pc.tolist())) == 1 and out.classes_per_object()["cube_6cm"] == 1, (pc, R.max())
    assert placements.shape == (12, 4, 4)
    # each placement puts the class shape (the representative's points, its own frame) onto its
    # own edge: against the object-frame points of that part (cKDTree), and the 12 placements
    # reach 12 different edges (their centres at the 12 edge midpoints)
    fine = db45.fine_cloud(db45.index("cube_6cm"))
    rep = int(pc[0])
    shape = np.asarray(pdb.parts.fine_points[rep])[np.asarray(pdb.parts.fine_mask[rep])]
    hit = []
    for j in range(12):
        on_obj = shape @ placements[j, :3, :3].T + placements[j, :3, 3]
        assert _oracle_rms(on_obj, fine[parts[j].fine_idx]) < 1.5e-3, j
        mid = on_obj.mean(0)
        hit.append(int(np.argmin([np.linalg.norm(mid - 0.5 * (a + b)) for a, b in segs])))
    assert sorted(hit) == list(range(12))
    # the edges are unique to the cube among these parts: distinctiveness 1; a placement is rigid
    np.testing.assert_allclose(np.asarray(out.evidence), 1.0)
    np.testing.assert_allclose(np.einsum("pij,pkj->pik", placements[:, :3, :3], placements[:, :3, :3]),
                               np.tile(np.eye(3), (12, 1, 1)), atol=1e-4)


def test_part_fit_cache_reads_back_and_sets_a_damaged_entry_aside(cube_parts, residuals, tmp_path, monkeypatch):
    """load_part_fit: computed once, read back without computing, and a damaged entry is moved
    aside (kept as .damaged) and computed again. The computation is the matrix fixture's (the
    same pairs) so that only the cache is under test here."""
    from tactile_jax.analysis import congruence
    pdb = cube_parts[0]
    P = pdb.n_parts
    calls = []

    def fake(part_db, n_points, progress, poses):
        calls.append(n_points)
        return residuals, np.tile(np.eye(4, dtype=np.float32), (P, P, 1, 1))

    monkeypatch.setattr(congruence, "part_fit_matrix", fake)
    R, T = tj.analysis.load_part_fit(pdb, out=tmp_path, n_points=600, progress=False)
    np.testing.assert_array_equal(R, residuals)
    R2, T2 = tj.analysis.load_part_fit(pdb, out=tmp_path, n_points=600, progress=False)
    assert len(calls) == 1
    np.testing.assert_array_equal(R2, residuals)
    np.testing.assert_array_equal(T2, T)
    (f,) = tmp_path.glob("partfit-*.npz")
    f.write_bytes(b"not an npz")
    R3, _ = tj.analysis.load_part_fit(pdb, out=tmp_path, n_points=600, progress=False)
    assert len(calls) == 2 and f.exists() and f.with_name(f.name + ".damaged").exists()
    np.testing.assert_array_equal(R3, residuals)
    # the statistics from it: every part its own class (no two of one object fit both ways
    # here: A and B are congruent, but C is half of A), evidence 1 where no other object fits
    db2, rep = tj.analysis.load_part_statistics(pdb, out=tmp_path, n_points=600, progress=False)
    assert len(calls) == 2
    assert rep["n_classes"] == sum(db2.classes_per_object().values())
    np.testing.assert_allclose(np.asarray(db2.evidence), tj.analysis.distinctiveness(residuals, np.asarray(pdb.part_object)))
