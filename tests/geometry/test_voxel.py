import numpy as np
import pytest

from tactile_jax.geometry.voxel import occupied_voxel_ids, voxel_filter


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


def test_packed_keys_and_the_row_sort_fallback_agree(rng):
    """The 1-D packed sort and np.unique's row sort (the fallback for a cloud wider than 2²¹
    voxels) give the same centroids in the same order; the coverage ids count the same voxels
    as the set of keys, and a point a kilometre away is an error, not a wrapped id."""
    pts = rng.uniform(-0.05, 0.05, (3000, 3))
    res = 0.004
    want = np.unique(np.floor(pts / res).astype(np.int64), axis=0)        # lexicographic rows
    got = voxel_filter(pts, res)
    np.testing.assert_array_equal(np.floor(got / res).astype(np.int64), want)
    wide = np.concatenate([pts, [[12e3, 0, 0]]])        # 3·10⁶ voxels away: the row-sort fallback
    got_wide = voxel_filter(wide, res)
    np.testing.assert_array_equal(got_wide[:-1], got)
    ids = occupied_voxel_ids(pts, res)
    keys = {tuple(k) for k in np.floor(pts / res).astype(np.int64).tolist()}      # the set of keys
    assert len(ids) == len(keys) == len(want) and (np.diff(ids) > 0).all()
    # ids of separate calls compare: the union of two halves' ids is the whole cloud's
    np.testing.assert_array_equal(np.union1d(occupied_voxel_ids(pts[:1500], res),
                                             occupied_voxel_ids(pts[1500:], res)), ids)
    with pytest.raises(ValueError, match="in metres"):
        occupied_voxel_ids(np.array([[5000.0, 0, 0]]), 0.001)
