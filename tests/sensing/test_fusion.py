import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tactile_jax.geometry.voxel import voxel_filter
from tactile_jax.sensing.fusion import (FREE, OCCUPIED, UNKNOWN, add_points, box_samples,
                                        empty_cloud, empty_occupancy, free_space_cloud, mark,
                                        mark_swept_links)


def test_streamed_cloud_equals_voxel_filter_of_all_points(rng):
    res = 0.003
    batches = [rng.uniform(-0.05, 0.05, (200, 3)) for _ in range(5)]
    valids = [rng.uniform(size=200) < 0.7 for _ in range(5)]
    step = jax.jit(lambda c, p, v: add_points(c, p, v, res))
    cloud = empty_cloud(4096)
    for p, v in zip(batches, valids):
        cloud = step(cloud, jnp.asarray(p, jnp.float32), jnp.asarray(v))
    allp = np.concatenate([p[v] for p, v in zip(batches, valids)])
    want = voxel_filter(allp, res)
    got = np.asarray(cloud.points)[np.asarray(cloud.mask)]
    assert not bool(cloud.overflow) and len(got) == len(want)
    key = lambda a: np.lexsort(np.floor(a / res).T[::-1])
    np.testing.assert_allclose(got[key(got)], want[key(want)], atol=2e-6)
    assert float(cloud.count.sum()) == len(allp)


def test_cloud_overflow_is_reported_and_shapes_fixed(rng):
    cloud = empty_cloud(64)
    cloud = add_points(cloud, jnp.asarray(rng.uniform(-0.1, 0.1, (500, 3)), jnp.float32),
                       jnp.ones(500, bool), 0.003)
    assert bool(cloud.overflow) and int(cloud.mask.sum()) == 64 and cloud.points.shape == (64, 3)
    empty = add_points(empty_cloud(16), jnp.zeros((4, 3)), jnp.zeros(4, bool), 0.003)
    assert not bool(empty.mask.any()) and not bool(empty.overflow)


def test_occupancy_marks_and_free_space_cloud():
    occ = empty_occupancy(jnp.zeros(3), size=32, res=0.02)            # 64 cm cube
    # a swept box (one sample, one link) of 10 cm around (0.1, 0, 0): free
    samples = jnp.asarray(box_samples(np.array([0.05, 0.05, 0.05]), 0.01), jnp.float32)
    R = jnp.eye(3)[None, None]
    t = jnp.array([[[0.1, 0.0, 0.0]]])
    occ = mark_swept_links(occ, R, t, jnp.ones((1, 1), bool), samples, jnp.array([0.05, 0.05, 0.05]))
    contact = jnp.array([[0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    occ = mark(occ, contact, jnp.ones(2, bool), OCCUPIED)
    occ = mark(occ, contact, jnp.ones(2, bool), FREE)                 # free never overwrites
    st = np.asarray(occ.state)
    # oracle: the cells whose centres lie inside the box shrunk by 2 mm, less the occupied ones
    g = np.arange(32)
    centres = np.asarray(occ.origin) + (np.stack(np.meshgrid(g, g, g, indexing="ij"), -1) + 0.5) * 0.02
    inside = np.all(np.abs(centres - [0.1, 0, 0]) <= 0.048, -1)
    assert (st == OCCUPIED).sum() == 2
    np.testing.assert_array_equal(st == FREE, inside & (st != OCCUPIED))
    assert st[0, 0, 0] == UNKNOWN
    cloud = add_points(empty_cloud(8), contact, jnp.ones(2, bool), 0.003)
    pts, m = free_space_cloud(occ, cloud, s_obj_max=0.2, res_free=0.04, occ_res=0.02)
    pts, m = np.asarray(pts)[np.asarray(m)], None
    assert len(pts) > 0
    # oracle: the 4 cm cubes of the grid's lattice (2 × 2 × 2 cells) whose cells are all free, with
    # their centre inside box B (eq. 4: centred at the contact centroid, sides B^cont + 2 s)
    free = (st == FREE).reshape(16, 2, 16, 2, 16, 2).all(axis=(1, 3, 5))
    cub = np.argwhere(free)
    centres = np.asarray(occ.origin) + (cub * 2 + 1 + 0.5) * 0.02      # the central cell's centre
    half_b = 0.5 * np.array([0.1, 0.0, 0.0]) + 0.2
    want = centres[np.all(np.abs(centres - [0.05, 0, 0]) <= half_b, -1)]
    assert len(want) > 0
    np.testing.assert_allclose(np.array(sorted(map(tuple, pts))), np.array(sorted(map(tuple, want))), atol=1e-6)
    # every point is a free cell centre, about res_free / 2 inside the swept box (less its 2 mm
    # margin and half a cell), in every axis
    idx = np.floor((pts - np.asarray(occ.origin)) / 0.02).astype(int)
    assert np.all(st[tuple(idx.T)] == FREE)
    assert np.all(np.abs(pts - [0.1, 0, 0]) <= 0.048 - 0.01 + 1e-6)
    # the buffer keeps the cubes nearest the contact centroid when it is too small
    few, fm = free_space_cloud(occ, cloud, s_obj_max=0.2, res_free=0.04, occ_res=0.02, capacity=3)
    few = np.asarray(few)[np.asarray(fm)]
    d = np.sort(np.linalg.norm(want - [0.05, 0, 0], axis=1))
    np.testing.assert_allclose(np.sort(np.linalg.norm(few - [0.05, 0, 0], axis=1)), d[:3], atol=1e-6)
    with pytest.raises(ValueError, match="res_free"):
        free_space_cloud(occ, cloud, res_free=0.05, occ_res=0.02)
