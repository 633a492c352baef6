"""Optional cross-check of the JAX FPFH against Open3D (skipped unless open3d is installed).

Open3D weights neighbour histograms slightly differently, so agreement is checked by cosine
similarity rather than equality.
"""

import numpy as np
import pytest
import trimesh


o3d = pytest.importorskip("open3d", exc_type=ImportError)


def test_fpfh_agrees_with_open3d():
    mesh = trimesh.creation.annulus(0.02, 0.04, 0.03)
    mesh = trimesh.boolean.union([mesh, trimesh.creation.box((0.1, 0.02, 0.02))], engine="manifold")
    pts, face = trimesh.sample.sample_surface_even(mesh, 3000, seed=3)
    nrm = mesh.face_normals[face]
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.normals = o3d.utility.Vector3dVector(nrm)
    theirs = np.asarray(o3d.pipelines.registration.compute_fpfh_feature(
        pc, o3d.geometry.KDTreeSearchParamRadius(0.01)).data).T
    import jax.numpy as jnp
    from tactile_jax.geometry import fpfh, radius_neighbors_kdtree
    idx, valid = radius_neighbors_kdtree(pts, 0.01, 64)
    ours = np.asarray(fpfh(jnp.asarray(pts, jnp.float32), jnp.asarray(nrm, jnp.float32),
                           jnp.asarray(idx), jnp.asarray(valid)))
    ok = (np.linalg.norm(theirs, axis=1) > 0) & (np.linalg.norm(ours, axis=1) > 0)
    cos = np.sum(ours[ok] * theirs[ok], 1) / np.linalg.norm(ours[ok], axis=1) / np.linalg.norm(theirs[ok], axis=1)
    print(f"\nJAX vs Open3D FPFH cosine: median {np.median(cos):.4f}, 5th pct {np.percentile(cos, 5):.4f}")
    assert np.median(cos) >= 0.99            # measured: 0.9997 (open3d 0.20)
