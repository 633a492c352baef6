import numpy as np

from tactile_jax.geometry.voxel import voxel_filter


def test_voxel_filter_matches_bruteforce_grouping(rng):
    pts = rng.uniform(-0.05, 0.05, (3000, 3))
    nrm = rng.normal(size=(3000, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    res = 0.01
    got, got_n = voxel_filter(pts, res, nrm)
    groups = {}
    for p, n in zip(pts, nrm):
        groups.setdefault(tuple(np.floor(p / res).astype(int)), []).append((p, n))
    assert len(got) == len(groups)
    want = {k: np.mean([p for p, _ in v], 0) for k, v in groups.items()}
    for p, n in zip(got, got_n):
        k = tuple(np.floor(p / res).astype(int))              # a centroid stays in its voxel
        np.testing.assert_allclose(p, want[k], atol=1e-12)
        assert abs(np.linalg.norm(n) - 1) < 1e-9


def test_voxel_filter_empty_and_opposite_normals():
    assert voxel_filter(np.zeros((0, 3)), 0.01).shape == (0, 3)
    p, n = voxel_filter(np.zeros((2, 3)) + 0.001, 0.01, np.array([[0, 0, 1.0], [0, 0, -1.0]]))
    assert p.shape == (1, 3) and np.isfinite(n).all() and abs(np.linalg.norm(n) - 1) < 1e-9
