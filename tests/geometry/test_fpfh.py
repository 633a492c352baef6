import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from tactile_jax.geometry import FPFH_DIM, fpfh, radius_neighbors, radius_neighbors_kdtree
from tactile_jax.geometry.fpfh import pair_features
from tactile_jax.geometry.reference import fpfh_reference


def _cos(a, b):
    na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    ok = (na > 0) & (nb > 0)
    return np.sum(a[ok] * b[ok], 1) / (na[ok] * nb[ok]), ok


def _jax_fpfh(points, normals, radius, k=48):
    idx, valid = radius_neighbors_kdtree(points, radius, k)
    return np.asarray(fpfh(jnp.asarray(points, jnp.float32), jnp.asarray(normals, jnp.float32),
                           jnp.asarray(idx), jnp.asarray(valid)))


@pytest.mark.parametrize("name", ["pitcher", "cuboid", "nut", "torus", "wrench"])
def test_fpfh_matches_numpy_reference_on_database_clouds(db45, name):
    i = db45.index(name)
    pts, nrm = db45.coarse_cloud(i), np.asarray(db45.coarse_normals[i])[np.asarray(db45.coarse_mask[i])]
    ref = fpfh_reference(pts, nrm, db45.params.feature_radius)
    got = _jax_fpfh(pts, nrm, db45.params.feature_radius)
    cos, ok = _cos(got, ref)
    assert ok.mean() > 0.99
    assert np.median(cos) >= 0.99 and np.percentile(cos, 5) > 0.95
    # the stored database features are the same computation (float32 values that sit on a bin
    # edge may fall either way with another padding, hence a similarity rather than equality)
    stored = np.asarray(db45.features[i])[np.asarray(db45.coarse_mask[i])]
    cos_s, _ = _cos(stored, got)
    assert np.median(cos_s) > 0.9999 and cos_s.min() > 0.95


def test_fpfh_properties_and_rigid_invariance(rng):
    mesh = trimesh.creation.cylinder(0.03, 0.06, sections=64)
    pts, face = trimesh.sample.sample_surface_even(mesh, 2500, seed=1)
    nrm = mesh.face_normals[face]
    f = _jax_fpfh(pts, nrm, 0.01)
    assert f.shape == (len(pts), FPFH_DIM) and np.isfinite(f).all()
    blocks = f.reshape(-1, 3, 11).sum(-1)
    np.testing.assert_allclose(blocks[blocks.sum(1) > 0], 100.0, rtol=1e-4)
    R = Rotation.random(random_state=3).as_matrix()
    g = _jax_fpfh(pts @ R.T + [0.1, -0.2, 0.3], nrm @ R.T, 0.01)
    cos, _ = _cos(f, g)
    assert np.median(cos) > 0.999


def test_fpfh_jit_vmap_and_brute_force_neighbours(rng):
    sphere = trimesh.creation.icosphere(3, radius=0.04)
    pts = trimesh.sample.sample_surface_even(sphere, 600, seed=2)[0].astype(np.float32)
    nrm = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    clouds = np.stack([pts, pts[::-1]])
    normals = np.stack([nrm, nrm[::-1]])
    mask = jnp.ones((2, len(pts)), bool)

    def one(p, n, m):   # the estimator's path: brute-force neighbourhoods inside jit
        idx, valid = radius_neighbors(p, m, 0.012, k=32)
        return fpfh(p, n, idx, valid)

    batched = jax.jit(jax.vmap(one))(jnp.asarray(clouds), jnp.asarray(normals), mask)
    for b in range(2):
        single = one(jnp.asarray(clouds[b]), jnp.asarray(normals[b]), mask[b])
        np.testing.assert_allclose(batched[b], single, atol=1e-4)
    np.testing.assert_allclose(batched[0], batched[1][::-1], atol=1e-4)
    ref = fpfh_reference(pts, nrm, 0.012)
    cos, _ = _cos(np.asarray(batched[0]), ref)
    assert np.median(cos) >= 0.99


def test_pair_features_degenerate_pairs_are_flagged_not_nan():
    p = jnp.zeros(3)
    n = jnp.array([0.0, 0.0, 1.0])
    th, al, ph, ok = pair_features(p, n, p, n)                  # coincident
    assert not bool(ok) and all(np.isfinite(float(x)) for x in (th, al, ph))
    th, al, ph, ok = pair_features(p, n, jnp.array([0, 0, 0.01]), n)   # along the normal
    assert not bool(ok) and np.isfinite(float(th))
    th, al, ph, ok = pair_features(p, n, jnp.array([0.01, 0, 0]), n)   # coplanar neighbour
    assert bool(ok) and abs(float(ph)) < 1e-6 and abs(float(al)) < 1e-6 and abs(float(th)) < 1e-6
