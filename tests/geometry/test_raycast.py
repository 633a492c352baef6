import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from tactile_jax.geometry import ray_cast, ray_cast_many, triangles_from_mesh
from tactile_jax.objects import make_object


def test_ray_cast_matches_trimesh(rng):
    mesh = make_object("teapot")
    tris = triangles_from_mesh(mesh.vertices, mesh.faces)
    n = 3000
    origins = rng.normal(size=(n, 3))
    origins = 0.3 * origins / np.linalg.norm(origins, axis=1, keepdims=True)
    target = rng.uniform(-0.06, 0.06, (n, 3))
    dirs = target - origins
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t, face = ray_cast_many(tris, jnp.asarray(origins, jnp.float32), jnp.asarray(dirs, jnp.float32))
    t, face = np.asarray(t), np.asarray(face)
    ref = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)     # independent (rtree) oracle
    loc, ray_i, _ = ref.intersects_location(origins, dirs, multiple_hits=False)
    want = np.full(n, np.inf)
    want[ray_i] = np.linalg.norm(loc - origins[ray_i], axis=1)
    assert (np.isfinite(want) == np.isfinite(t)).mean() > 0.998   # grazing edge hits may differ
    both = np.isfinite(want) & np.isfinite(t)
    assert both.sum() > 1000
    assert np.median(np.abs(t[both] - want[both])) < 1e-6
    assert np.abs(t[both] - want[both]).max() < 2e-4
    assert ((face >= 0) == np.isfinite(t)).all()


def test_vmap_equals_single_calls_and_padding_is_inert(rng):
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    tris = triangles_from_mesh(box.vertices, box.faces, capacity=64)
    assert int(tris.mask.sum()) == 12
    o = jnp.asarray(rng.uniform(-0.3, 0.3, (17, 3)), jnp.float32)
    d = -o
    t, f = jax.vmap(ray_cast, (None, 0, 0))(tris, o, d)
    for i in range(17):
        ti, fi = ray_cast(tris, o[i], d[i])
        assert float(ti) == float(t[i]) and int(fi) == int(f[i])
    # a ray from outside towards the centre enters a face: t < 1 and hit point on the box
    p = np.asarray(o + t[:, None] * d)
    np.testing.assert_allclose(np.abs(p).max(1), 0.05, atol=1e-6)
    miss_t, miss_f = ray_cast(tris, jnp.array([1.0, 1, 1]), jnp.array([1.0, 0, 0]))
    assert np.isinf(float(miss_t)) and int(miss_f) == -1
    zero_t, _ = ray_cast(tris, jnp.array([1.0, 1, 1]), jnp.zeros(3))   # degenerate ray: no NaN
    assert not np.isnan(float(zero_t))
