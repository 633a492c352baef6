import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

from tactile_jax.geometry import DistanceField, build_distance_field, field_distance, field_nearest
from tactile_jax.geometry.distance_field import select

D_OUTLIER = 0.20


def _queries(rng, field, cloud, n=20000):
    lo = np.asarray(field.origin)
    hi = lo + float(field.cell) * (field.dist.shape[-1] - 1)
    uniform = rng.uniform(lo, hi, (n, 3))
    near = cloud[rng.integers(0, len(cloud), n)] + rng.normal(size=(n, 3)) * 0.002
    return np.clip(np.concatenate([uniform, near]), lo, hi)


def test_inside_grid_against_kdtree_all_objects(db45, rng):
    """Acceptance: lookups inside the grid agree with cKDTree within half a cell, for all 45."""
    worst = {}
    for i, name in enumerate(db45.names):
        fld = select(db45.field, i)
        cloud = db45.fine_cloud(i)
        q = _queries(rng, fld, cloud, 4000)
        truth = cKDTree(cloud).query(q)[0]
        h = float(fld.cell)
        pts = jnp.asarray(db45.fine_points[i])
        d_near, j = jax.vmap(lambda p: field_nearest(fld, pts, p))(jnp.asarray(q, jnp.float32))
        err = np.asarray(d_near) - truth
        assert err.min() > -1e-5 * max(1, h)                       # a real point: never below
        assert err.max() < 0.5 * h, (name, err.max() / h)
        np.testing.assert_allclose(np.linalg.norm(cloud[np.asarray(j)] - q, axis=1), d_near, atol=1e-6)
        d_fast = np.asarray(jax.vmap(lambda p: field_distance(fld, p))(jnp.asarray(q, jnp.float32)))
        fast = np.abs(d_fast - truth) / h
        worst[name] = (err.max() / h, fast.max(), np.percentile(fast, 99))
    # the fast trilinear path: documented bounds in tactile_jax.geometry.distance_field
    assert max(w[1] for w in worst.values()) < 0.8
    assert max(w[2] for w in worst.values()) < 0.5
    print("\nworst accurate-path error (cells):", max(worst.items(), key=lambda kv: kv[1][0]))
    print("worst fast-path error (cells):", max(worst.items(), key=lambda kv: kv[1][1]))
    print("worst fast-path p99 (cells):", max(worst.items(), key=lambda kv: kv[1][2]))


def test_outside_grid_is_a_tight_lower_bound(db45, rng):
    """Acceptance: outside the grid, never above the truth and never a cell below it."""
    # one program for every object: the queries keep one shape, and those inside the grid are
    # dropped after the call
    dist = jax.jit(jax.vmap(field_distance, in_axes=(None, 0)))
    for i in range(0, 45, 4):
        fld = select(db45.field, i)
        cloud = db45.fine_cloud(i)
        dirs = rng.normal(size=(6000, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        q = cloud.mean(0) + dirs * rng.uniform(0.05, 0.6, (6000, 1))
        u = (q - np.asarray(fld.origin)) / float(fld.cell)
        outside = ((u < 0) | (u > fld.dist.shape[-1] - 1)).any(1)
        est = np.asarray(dist(fld, jnp.asarray(q, jnp.float32)))[outside]
        q = q[outside]
        truth = cKDTree(cloud).query(q)[0]
        assert np.all(est <= truth + 1e-5)
        relevant = truth < D_OUTLIER                                # where eq. 5 is not saturated
        assert relevant.sum() > 100
        below = truth[relevant] - est[relevant]
        assert below.max() <= 0.75 * float(fld.far_cell) and below.max() < 0.01   # < 1 far cell
        assert np.all(est[truth >= D_OUTLIER + 0.03] >= D_OUTLIER)  # saturates correctly


def test_synthetic_plane_exact_and_gradient_finite():
    g = np.linspace(-0.05, 0.05, 41)
    cloud = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)
    fld = DistanceField(*map(jnp.asarray, build_distance_field(cloud, 33, 0.02, 24, 0.22)))
    for z in (0.005, 0.012, -0.017):
        d = field_distance(fld, jnp.array([0.0013, -0.0021, z]))
        assert float(d) == pytest.approx(abs(z), abs=0.3 * float(fld.cell))
    grad = jax.grad(lambda p: field_distance(fld, p))(jnp.array([0.0, 0.0, 0.01]))
    assert bool(jnp.isfinite(grad).all()) and float(grad[2]) > 0.5
    pts = jnp.asarray(cloud, jnp.float32)
    for p in (pts[100], jnp.array([0.0, 0.0, 0.3]), jnp.array([2.0, -3.0, 1.0])):  # on, beyond
        g1 = jax.grad(lambda x: field_distance(fld, x))(p)
        g2 = jax.grad(lambda x: field_nearest(fld, pts, x)[0])(p)
        assert bool(jnp.isfinite(g1).all() & jnp.isfinite(g2).all())
    far = field_distance(fld, jnp.array([0.0, 0.0, 1.0]))          # straight out of a face
    assert float(far) == pytest.approx(1.0, abs=0.01) and float(far) <= 1.0 + 1e-6


def test_traced_object_id_compiles_once_and_vmap_matches_singles(db45, rng):
    pts = jnp.asarray(rng.uniform(-0.15, 0.15, (64, 3)), jnp.float32)
    ids = jnp.asarray(rng.integers(0, 45, 64), jnp.int32)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def lookup(fields, obj, p):
        return field_distance(fields, p, obj=obj)

    chex.clear_trace_counter()
    batched = jax.vmap(lookup, (None, 0, 0))(db45.field, ids, pts)
    singles = np.array([float(lookup(db45.field, ids[k], pts[k])) for k in range(64)])
    np.testing.assert_allclose(np.asarray(batched), singles, rtol=1e-6, atol=1e-7)
    assert np.isfinite(singles).all()
    # indexing a stack equals looking up the selected single field
    for k in range(0, 64, 9):
        one = field_distance(select(db45.field, int(ids[k])), pts[k])
        assert float(one) == pytest.approx(singles[k], rel=1e-6, abs=1e-7)
    d_stack, j_stack = jax.vmap(lambda o, p: field_nearest(db45.field, db45.fine_points, p, obj=o))(ids, pts)
    for k in range(0, 64, 9):
        d1, j1 = field_nearest(select(db45.field, int(ids[k])), db45.fine_points[int(ids[k])], pts[k])
        assert int(j1) == int(j_stack[k]) and float(d1) == pytest.approx(float(d_stack[k]), rel=1e-6)


def test_field_inside_against_trimesh_on_all_objects(db45, rng):
    """field_inside (the normals' vote at the nearest node and the winding-number table) against
    trimesh's inside test of the true meshes, for points more than a grid cell off the surface,
    in the box 3 cm around each of the 45 objects: at least 99.9 % agree in all, and every point
    does on the solids (sphere, cuboid, nut, cone, star prism) and on the open cavities that the
    vote alone reads as solid (martini glass, wine glass, cup, mug: the scan saw into them). Its
    known misses are cavities the laser never saw into (the bent pipe's bore, the pitcher's
    body): they read inside. Jitted, vmapped over objects and points, equal to single calls."""
    import trimesh

    from tactile_jax.geometry import field_inside
    from tactile_jax.objects import make_object

    f = jax.jit(jax.vmap(lambda db, p, o: field_inside(db.field, db.fine_points, db.fine_normals, p, o),
                         in_axes=(None, 0, 0)))
    agree = total = 0
    unseen = ("pipe_elbow", "pitcher")
    for o, name in enumerate(db45.names):
        mesh = make_object(name)
        lo, hi = mesh.bounds
        p = rng.uniform(lo - 0.03, hi + 0.03, (300, 3))
        if name in ("martini_glass", "wine_glass", "cup"):      # and as many in the bowl's box
            top = np.array([lo[0], lo[1], (lo[2] + hi[2]) / 2])
            p = np.concatenate([p, np.random.default_rng(o).uniform(top, hi, (300, 3))])
        keep = np.abs(trimesh.proximity.signed_distance(mesh, p)) > float(db45.field.cell[o])
        got = np.asarray(f(db45, jnp.asarray(p, jnp.float32), jnp.full(len(p), o)))[keep]
        want = mesh.contains(p)[keep]
        agree += (got == want).sum()
        total += keep.sum()
        if name in ("sphere", "cuboid", "nut", "mug"):
            assert want.any() and (~want).any(), name
        if name not in unseen:
            assert not (got & ~want).any(), (name, p[keep][got & ~want])     # nothing outside reads inside
        if name in ("sphere", "cuboid", "nut", "cone_r4_h15", "star_prism", "mug", "martini_glass",
                    "wine_glass", "cup"):
            np.testing.assert_array_equal(got, want, err_msg=name)
    assert agree >= 0.999 * total, (agree, total)
    o = db45.index("sphere")
    p = jnp.asarray([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]], jnp.float32)            # centre; far outside
    single = [bool(field_inside(db45.field, db45.fine_points, db45.fine_normals, q, o)) for q in p]
    assert single == [True, False] == np.asarray(f(db45, p, jnp.full(2, o))).tolist()


def test_winding_numbers_against_a_numpy_sum_and_a_sphere():
    """winding_numbers (JAX, blocks of 1,024 queries, padded points) equals the sum of its
    definition in NumPy float64, Σ a n·(p − q) / (4π |p − q|³), to 1e-4; and for an oriented
    sample of a sphere it is 1 ± 0.05 inside and 0 ± 0.05 outside, more than a point spacing off
    the surface (float32, the default areas of point_areas)."""
    from tactile_jax.geometry.distance_field import point_areas, winding_numbers

    rng = np.random.default_rng(3)
    n = rng.normal(size=(1500, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    pts = 0.05 * n
    q = rng.uniform(-0.08, 0.08, (1100, 3))                # one full block of queries and a part
    a = point_areas(pts)
    assert abs(a.sum() / (4 * np.pi * 0.05 ** 2) - 1) < 0.15      # the shares add up to the area
    d = pts[None] - q[:, None]
    r = np.maximum(np.linalg.norm(d, axis=-1), 5e-4)
    want = ((d * (n * a[:, None])[None]).sum(-1) / r ** 3).sum(1) / (4 * np.pi)
    got = winding_numbers(pts, n, q)
    np.testing.assert_allclose(got, want, atol=1e-4)
    np.testing.assert_allclose(winding_numbers(pts, n, q, areas=a), got, atol=1e-6)
    rq = np.linalg.norm(q, axis=1)
    assert np.abs(got[rq < 0.04] - 1).max() < 0.05 and np.abs(got[rq > 0.06]).max() < 0.05


def test_a_wind_cloud_of_the_wrong_shape_is_refused_before_the_build():
    """build_distance_field names ``wind_cloud`` and both shapes when its points and normals
    disagree or are empty, instead of tabulating a winding number of a misread cloud."""
    cloud = np.random.default_rng(0).normal(size=(50, 3)) * 0.02
    for wc in ((cloud, cloud[:49]), (cloud[:, :2], cloud[:, :2]), (cloud[:0], cloud[:0])):
        with pytest.raises(ValueError, match=r"wind_cloud: expected \(points, normals\)"):
            build_distance_field(cloud, 16, 0.02, 8, 0.22, wind_cloud=wc)


def _disk_distance_np(q, p, n, radius):
    """The surfel distance of NumPy: to the disk of ``radius`` at p with normal n."""
    delta = q - p
    dn = (delta * n).sum(-1)
    t = np.sqrt(np.maximum((delta * delta).sum(-1) - dn * dn, 0.0))
    return np.sqrt(dn * dn + np.maximum(t - radius, 0.0) ** 2)


def test_surfel_distance_against_a_kdtree_oracle_and_the_true_surface(db45, rng):
    """field_surfel_distance = min(field, disk distance at the nearest stored point): against
    NumPy with cKDTree's exact nearest point, under jit with a traced radius (one program for
    every radius), vmap equal to single calls, and on points sampled on the true meshes far
    below the field's own floor (the reason it exists)."""
    import trimesh
    from tactile_jax.geometry import field_surfel_distance

    # the database is an argument, not a closure: a closed-over database is folded into the
    # program as constants, which XLA then spends its time on
    @jax.jit
    @chex.assert_max_traces(n=1)
    def surfel_(field, points, normals, obj, q, radius):
        return jax.vmap(lambda p: field_surfel_distance(field, points, normals, p, radius, obj))(q)

    def surfel(obj, q, radius):
        return surfel_(db45.field, db45.fine_points, db45.fine_normals, obj, q, radius)

    fast_ = jax.jit(jax.vmap(lambda f, o, p: field_distance(f, p, o), (None, None, 0)))

    def fast(obj, q):
        return fast_(db45.field, obj, q)
    chex.clear_trace_counter()
    for name in ("sphere", "mug"):
        i = db45.names.index(name)
        mesh = db45.mesh(i)
        on, face = trimesh.sample.sample_surface(mesh, 512, seed=i)
        off = on + mesh.face_normals[face] * rng.uniform(0.001, 0.01, (512, 1))     # 1-10 mm outside
        q = np.concatenate([on, off]).astype(np.float32)
        m = np.asarray(db45.fine_mask[i])
        fp, fn = np.asarray(db45.fine_points[i])[m], np.asarray(db45.fine_normals[i])[m]
        _, j = cKDTree(fp).query(q)
        d_field = np.asarray(fast(i, jnp.asarray(q)))
        h = float(db45.field.cell[i])
        for radius in (0.0, 0.001):
            got = np.asarray(surfel(jnp.int32(i), jnp.asarray(q), jnp.float32(radius)))
            want = np.minimum(d_field, _disk_distance_np(q, fp[j], fn[j], radius))
            err = np.abs(got - want)
            # field_nearest's candidate is the exact nearest point in nearly all queries; where it
            # is another one (as near within 0.25 h), its disk differs by about that much
            assert np.mean(err < 1e-5) > 0.98, (name, radius, np.mean(err < 1e-5))
            assert err.max() < 0.3 * h, (name, radius, err.max() / h)
            assert np.all(got <= d_field + 1e-7)                          # never above the field
        # on the true surface: the field reads 1-2 mm, the disks a few tenths of a millimetre
        on_d = np.sort(got[:512])[:460]                                   # the nearest 90 %
        floor_field = np.sqrt((np.sort(d_field[:512])[:460] ** 2).mean())
        floor_surfel = np.sqrt((on_d ** 2).mean())
        assert floor_surfel < 0.4e-3 and floor_surfel < 0.4 * floor_field, (name, floor_surfel, floor_field)
        # 1-10 mm outside: within a third of a millimetre of the exact distance in most queries
        exact = np.abs(trimesh.proximity.signed_distance(mesh, q[512:512 + 128]))
        assert np.median(np.abs(got[512:512 + 128] - exact)) < 0.3e-3, name
    # vmap equals single calls
    one_ = jax.jit(lambda f, c, n, o, p, r: field_surfel_distance(f, c, n, p, r, o))
    args = (db45.field, db45.fine_points, db45.fine_normals)
    ids = jnp.asarray(rng.integers(0, 45, 16), jnp.int32)
    pts = jnp.asarray(rng.uniform(-0.1, 0.1, (16, 3)), jnp.float32)
    batched = jax.vmap(one_, (None, None, None, 0, 0, None))(*args, ids, pts, 0.001)
    singles = np.array([float(one_(*args, ids[k], pts[k], 0.001)) for k in range(16)])
    np.testing.assert_allclose(np.asarray(batched), singles, rtol=1e-6, atol=1e-8)
    # a finite gradient where the query sits on a stored point (δ = 0: the double where)
    g = jax.grad(lambda p: one_(*args, jnp.int32(0), p, 0.001))(db45.fine_points[0, 0])
    assert bool(jnp.isfinite(g).all())
