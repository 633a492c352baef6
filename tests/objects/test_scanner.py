import numpy as np
import trimesh
from scipy.spatial import cKDTree

from tactile_jax.objects import ScannerConfig, make_object, scan_object, widest_unexplored_cone
from tactile_jax.objects.scanner import fibonacci_sphere


def test_widest_cone_finds_the_empty_hemisphere(rng):
    d = rng.normal(size=(3000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[d[:, 2] < -0.05]                              # only the lower hemisphere explored
    pts = 0.05 * d + [0.1, 0.2, 0.3]
    axis, half, vertex = widest_unexplored_cone(pts, fibonacci_sphere(4000))
    assert axis[2] > 0.97                                # cone opens upwards
    np.testing.assert_allclose(vertex, pts.mean(0))
    # the free cone about +z from the centroid (which sits inside the cap) reaches the rim
    v = pts - vertex
    up = np.arccos(np.clip(v[:, 2] / np.linalg.norm(v, axis=1), -1, 1)).min()
    assert abs(np.degrees(half) - np.degrees(up)) < 3.0
    # brute-force check: no cloud direction inside the cone
    v = pts - vertex
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    assert np.arccos(np.clip(v @ axis, -1, 1)).min() >= half - 1e-9


def test_scanner_hits_lie_on_the_surface_with_outward_normals(rng):
    mesh = make_object("mug")
    res = scan_object(mesh, ScannerConfig(n_side=64, max_scans=10, min_scans=4), rng)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, res.points[::7])
    assert dist.max() < 1e-6
    # normals point to the side the ray came from; on a watertight mesh that is outward
    np.testing.assert_allclose(np.abs(np.sum(res.normals[::7] * mesh.face_normals[tri], 1)), 1, atol=1e-6)
    orbit = np.linalg.norm(res.positions - res.points.mean(0), axis=1)
    assert np.all(orbit > 0.35)                          # on the 2 * s_obj_max bounding sphere
    assert len(res.coverage) <= 10 and np.all(np.diff(res.coverage) >= 0)


def test_scan_coverage_all_objects(db45):
    """Acceptance: >= 95% of uniform surface samples lie within two coarse voxels of the scan."""
    tol = 2 * db45.params.coarse_res
    cover, strict = {}, {}
    for i, name in enumerate(db45.names):
        mesh = db45.mesh(i)
        samples = trimesh.sample.sample_surface_even(mesh, 4000, seed=5)[0]
        d = cKDTree(db45.fine_cloud(i)).query(samples)[0]
        cover[name] = float(np.mean(d <= tol))
        strict[name] = float(np.mean(d <= db45.params.fine_res))
    worst = min(cover, key=cover.get)
    worst_strict = min(strict, key=strict.get)
    print(f"\nscan coverage within {tol * 1e3:.1f} mm: worst {worst} {cover[worst]:.4f}; "
          f"within {db45.params.fine_res * 1e3:.1f} mm: worst {worst_strict} {strict[worst_strict]:.4f}, "
          f"mean {np.mean(list(strict.values())):.4f}")
    assert cover[worst] >= 0.95, cover
