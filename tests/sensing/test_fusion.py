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


def test_swept_prisms_match_a_densely_sampled_sweep(rng):
    """mark_swept_prisms (exact intervals along the path) against a NumPy oracle that moves the
    boxes in 0.2 mm steps and tests every cell centre at every step; jitted, and vmap over
    motions equal to single calls. Occupied cells stay occupied."""
    from scipy.spatial.transform import Rotation

    from tactile_jax.sensing.fusion import empty_occupancy, mark_swept_prisms

    g, res = 24, 0.01
    occ = empty_occupancy(jnp.zeros(3), g, res)
    occ = occ._replace(state=occ.state.at[3, 4, 5].set(OCCUPIED))
    B = 3
    R = np.stack([Rotation.random(random_state=rng).as_matrix() for _ in range(B)]).astype(np.float32)
    t = rng.uniform(-0.06, 0.06, (B, 3)).astype(np.float32)
    half = rng.uniform(0.006, 0.03, (B, 3)).astype(np.float32)
    axis = rng.normal(size=3)
    axis = (axis / np.linalg.norm(axis)).astype(np.float32)
    length, shrink = np.float32(0.08), 0.002
    f = jax.jit(lambda o, a, L, v: mark_swept_prisms(o, R, t, half, a, L, v, shrink))
    got = np.asarray(f(occ, axis, length, True).state)

    idx = np.stack(np.meshgrid(*(np.arange(g),) * 3, indexing="ij"), -1).reshape(-1, 3)
    c = np.asarray(occ.origin) + (idx + 0.5) * res
    want = np.zeros(len(c), bool)
    margin = np.zeros(len(c))                              # how deep inside the nearest-to-inside step
    for s in np.arange(0.0, length + 1e-9, 0.0002):
        for b in range(B):
            u = (c - t[b] - s * axis) @ R[b]
            depth = np.min(half[b] - shrink - np.abs(u), -1)
            want |= depth >= 0
            margin = np.maximum(margin, depth)
    want = want.reshape((g,) * 3)
    free = got == FREE
    # cells the sampled sweep misses by less than its step are the only ones allowed to differ
    differ = (free != want) & (np.abs(margin.reshape((g,) * 3)) > 2e-4)
    assert not differ.any(), np.argwhere(differ)[:5]
    assert want.sum() > 100 and free.sum() >= 0.98 * want.sum()
    assert got[3, 4, 5] == OCCUPIED                        # occupied wins
    assert not (np.asarray(f(occ, axis, length, False).state) == FREE).any()      # no motion, no mark
    assert not (np.asarray(f(occ, axis, np.float32(-0.01), True).state) == FREE).any()
    # vmap over motions equals single calls
    axes = np.stack([axis, -axis]).astype(np.float32)
    lens = np.array([0.08, 0.03], np.float32)
    batched = jax.jit(jax.vmap(lambda a, L: mark_swept_prisms(occ, R, t, half, a, L, True, shrink).state))(axes, lens)
    for k in range(2):
        np.testing.assert_array_equal(np.asarray(batched[k]), np.asarray(f(occ, axes[k], lens[k], True).state))


def test_the_approach_marks_free_only_what_the_open_hand_passed_through():
    """mark_approach on a hand that came straight down onto a sphere and stopped 1.5 cm above
    it: the palm and link boxes swept back along its path are marked free, every free cell centre
    lies outside the sphere (the true SDF), and nothing below the hand is marked."""
    import tactile_jax as tj
    from tactile_jax.sensing import Gripper, build_true_geometry, sdf
    from tactile_jax.sensing.measure import Measurement, mark_approach

    geom = build_true_geometry([tj.make_object("sphere")])
    gripper = Gripper()
    _, _, link_R, link_t = gripper.kinematics(jnp.asarray(gripper.q_open, jnp.float32))
    # the hand points its EEF z down (world −z); its lowest point (EEF +z) ends 1.5 cm above the sphere
    R = jnp.asarray(np.diag([1.0, -1.0, -1.0]), jnp.float32)
    unit = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T                     # (8, 3)
    scaled = unit[None] * np.asarray(gripper.link_half_size)[:, None]                # (6, 8, 3)
    corners = np.asarray(link_t)[:, None] + np.einsum("lij,lkj->lki", np.asarray(link_R), scaled)
    reach = corners[..., 2].max()                                       # along EEF z
    top = float(np.asarray(tj.make_object("sphere").bounds)[1, 2])
    T_eef = jnp.eye(4).at[:3, :3].set(R).at[2, 3].set(top + 0.015 + reach)
    down = jnp.array([0.0, 0.0, -1.0])
    m = Measurement(None, None, T_eef, jnp.array(True), None, None, down, jnp.float32(0.2))
    occ = mark_approach(empty_occupancy(jnp.zeros(3), 64, 0.01, clearance=True), m, gripper, 0.01)
    free = np.argwhere(np.asarray(occ.state) == FREE)
    assert len(free) > 500
    centres = np.asarray(occ.origin) + (free + 0.5) * 0.01
    d = np.asarray(jax.vmap(lambda p: sdf(geom, 0, p))(jnp.asarray(centres, jnp.float32)))
    assert (d > 0).all(), d.min()
    # each free cell's clearance is certified: the true surface is at least that far
    clear = np.asarray(occ.clear)[tuple(free.T)]
    assert (clear > 0).all() and (d >= clear - 1e-4).all(), (d - clear).min()
    assert centres[:, 2].min() > top, (centres[:, 2].min(), top)         # the path is above, not below


def test_clearance_grid_against_a_numpy_sweep(rng):
    """The grid's clearance (FusionConfig.free_clearance) against NumPy: for link boxes, each
    reached cell centre's depth in the deepest box holding it; for swept prisms, the depth
    maximised over the path (a 0.1 mm-step oracle, to within that step). It changes no state,
    it is 0 off the swept volume, clearance_at reads it at points, jitted, and vmap equals single
    calls; a grid that keeps none refuses to be read."""
    from scipy.spatial.transform import Rotation

    from tactile_jax.sensing.fusion import clearance_at, mark_swept_prisms, swept_box_depth

    g, res, shrink = 24, 0.01, 0.002
    occ0 = empty_occupancy(jnp.zeros(3), g, res, clearance=True)
    idx = np.stack(np.meshgrid(*(np.arange(g),) * 3, indexing="ij"), -1).reshape(-1, 3)
    c = np.asarray(occ0.origin) + (idx + 0.5) * res
    # link boxes: 2 sweep samples × 2 links
    half = np.array([0.012, 0.02, 0.035], np.float32)
    R = np.stack([Rotation.random(random_state=rng).as_matrix() for _ in range(4)]).astype(np.float32).reshape(2, 2, 3, 3)
    t = rng.uniform(-0.05, 0.05, (2, 2, 3)).astype(np.float32)
    samples = jnp.asarray(box_samples(half, 0.006), jnp.float32)
    links = jax.jit(lambda o: mark_swept_links(o, R, t, jnp.ones((2, 2), bool), samples, half))
    occ = links(occ0)
    np.testing.assert_array_equal(np.asarray(occ.state),
                                  np.asarray(links(empty_occupancy(jnp.zeros(3), g, res)).state))
    want = np.zeros(len(c))
    for R_b, t_b in zip(R.reshape(-1, 3, 3), t.reshape(-1, 3)):
        want = np.maximum(want, np.min(half - shrink - np.abs((c - t_b) @ R_b), -1))
    got = np.asarray(occ.clear).reshape(-1)
    free = np.asarray(occ.state).reshape(-1) == FREE
    assert free.sum() > 50
    np.testing.assert_allclose(got[free], want[free], atol=1e-6)
    assert (got[~free] == 0).all()
    # swept prisms: 2 boxes moving 6 cm along a random axis
    Rp, tp = R[0], t[0]
    hp = np.array([[0.01, 0.015, 0.02], [0.02, 0.008, 0.012]], np.float32)
    axis = rng.normal(size=3)
    axis = (axis / np.linalg.norm(axis)).astype(np.float32)
    prism = jax.jit(lambda o, a, L: mark_swept_prisms(o, Rp, tp, hp, a, L, True, shrink))
    occp = prism(occ0, axis, jnp.float32(0.06))
    np.testing.assert_array_equal(np.asarray(occp.state),
                                  np.asarray(prism(empty_occupancy(jnp.zeros(3), g, res), axis, jnp.float32(0.06)).state))
    want = np.full(len(c), -np.inf)
    for s in np.arange(0.0, 0.06 + 1e-9, 0.0001):
        for b in range(2):
            want = np.maximum(want, np.min(hp[b] - shrink - np.abs((c - tp[b] - s * axis) @ Rp[b]), -1))
    got = np.asarray(occp.clear).reshape(-1)
    free = np.asarray(occp.state).reshape(-1) == FREE
    assert free.sum() > 100
    assert np.all(got[free] >= want[free] - 1e-6) and np.all(got[free] <= want[free] + 1e-4 + 1e-6)
    assert (got[~free] == 0).all()
    # the exact maximum over the path, single point, vmap equal to single calls
    u = rng.normal(size=(50, 3)).astype(np.float32) * 0.02
    v = rng.normal(size=(50, 3)).astype(np.float32)
    h = rng.uniform(0.005, 0.02, (50, 3)).astype(np.float32)
    batched = np.asarray(jax.jit(jax.vmap(lambda a, b, e: swept_box_depth(a, b, e, 0.05)))(u, v, h))
    ss = np.linspace(0, 0.05, 20001)
    for k in range(50):
        dense = np.min(h[k] - np.abs(u[k] - ss[:, None] * v[k]), -1).max()
        assert batched[k] == pytest.approx(dense, abs=1e-5)
        assert batched[k] == pytest.approx(float(swept_box_depth(u[k], v[k], h[k], 0.05)), abs=1e-7)
    # clearance_at: the value of the cell of each point, 0 outside the grid
    pts = np.concatenate([c[free][:20], [[1.0, 1.0, 1.0]]]).astype(np.float32)
    np.testing.assert_allclose(np.asarray(jax.jit(clearance_at)(occp, jnp.asarray(pts))),
                               np.append(got[free][:20], 0.0), atol=1e-7)
    with pytest.raises(ValueError, match="keeps no clearance"):
        clearance_at(empty_occupancy(jnp.zeros(3), g, res), jnp.asarray(pts))


def test_grasp_ids_follow_the_voxels_and_leave_the_cloud_unchanged(rng):
    """With grasp ids the cloud's points and counts are those of the plain cloud, and each slot
    holds the last grasp (add_points call) that added a raw point to its voxel: against a NumPy
    grouping of the raw points by voxel. Under jit; vmap over clouds equals single calls."""
    res = 0.003
    batches = [rng.uniform(-0.02, 0.02, (150, 3)).astype(np.float32) for _ in range(4)]   # voxels shared
    valids = [rng.uniform(size=150) < 0.8 for _ in range(4)]
    step = jax.jit(lambda c, p, v: add_points(c, p, v, res))
    plain, tagged = empty_cloud(4096), empty_cloud(4096, grasp_ids=True)
    assert plain.grasp is None and int(tagged.n_grasps) == 0
    for p, v in zip(batches, valids):
        plain, tagged = step(plain, jnp.asarray(p), jnp.asarray(v)), step(tagged, jnp.asarray(p), jnp.asarray(v))
    np.testing.assert_array_equal(np.asarray(tagged.points), np.asarray(plain.points))
    np.testing.assert_array_equal(np.asarray(tagged.count), np.asarray(plain.count))
    assert int(tagged.n_grasps) == 4
    g, m = np.asarray(tagged.grasp), np.asarray(tagged.mask)
    assert (g[~m] == -1).all() and (g[m] >= 0).all()
    last = {}
    for gi, (p, v) in enumerate(zip(batches, valids)):
        for q in p[v]:
            last[tuple(np.floor(q / res).astype(int))] = gi
    got = {tuple(np.floor(q / res).astype(int)): int(gi) for q, gi in zip(np.asarray(tagged.points)[m], g[m])}
    assert got == last and len(set(last.values())) == 4
    assert len(last) < sum(v.sum() for v in valids)                     # grasps shared voxels
    # vmap over two clouds equals the single calls
    two = jax.tree.map(lambda a: jnp.stack([a, a]), empty_cloud(512, grasp_ids=True))
    pp = jnp.stack([jnp.asarray(batches[0]), jnp.asarray(batches[1])])
    vv = jnp.stack([jnp.asarray(valids[0]), jnp.asarray(valids[1])])
    both = jax.jit(jax.vmap(lambda c, p, v: add_points(c, p, v, res)))(two, pp, vv)
    for i in range(2):
        one = step(empty_cloud(512, grasp_ids=True), pp[i], vv[i])
        for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(both)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[i])
