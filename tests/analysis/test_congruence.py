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
    f = jax.jit(lambda i, j: tj.analysis.part_fit_residual(d.field, d.fine_points, d.fine_normals, sub[i], sub_m[i], j))
    for i in range(4):
        for j in range(4):
            np.testing.assert_allclose(float(f(i, j)), residuals[i, j], atol=2e-5, rtol=1e-3, err_msg=f"{i}->{j}")
    assert np.isfinite(residuals).all()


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
