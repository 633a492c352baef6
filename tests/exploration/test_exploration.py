import jax
import jax.numpy as jnp
import numpy as np

from tactile_jax.exploration import cone_directions, cone_wrist_pose, random_wrist_pose, widest_cone
from tactile_jax.objects.scanner import widest_unexplored_cone
from tactile_jax.sensing.fusion import add_points, empty_cloud


def _cloud(points):
    return add_points(empty_cloud(2048), jnp.asarray(points, jnp.float32), jnp.ones(len(points), bool), 0.003)


def test_widest_cone_matches_numpy_oracle(rng):
    d = rng.normal(size=(1500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = 0.05 * d[d[:, 0] < 0.2] + [0.02, -0.01, 0.03]
    cloud = _cloud(pts)
    dirs = cone_directions(800)
    axis, half, vertex = jax.jit(widest_cone)(cloud, dirs)
    kept = np.asarray(cloud.points)[np.asarray(cloud.mask)]
    w = np.asarray(cloud.count)[np.asarray(cloud.mask)]
    np.testing.assert_allclose(vertex, (kept * w[:, None]).sum(0) / w.sum(), atol=1e-6)
    # oracle: brute force in float64 over the same candidate axes, from the same vertex
    v = kept - np.asarray(vertex, np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    ang = np.arccos(np.clip(np.asarray(dirs, np.float64) @ v.T, -1, 1)).min(1)
    best = int(np.argmax(ang))
    np.testing.assert_allclose(axis, np.asarray(dirs)[best], atol=1e-6)
    assert abs(float(half) - ang[best]) < 1e-4
    assert float(axis[0]) > 0.9                               # opens towards the empty +x side
    # the scanner's NumPy search agrees on the direction for the unweighted centroid
    ax_np, _, _ = widest_unexplored_cone(kept, np.asarray(dirs), max_points=10**6)
    assert float(np.dot(ax_np, np.asarray(axis))) > 0.95


def test_wrist_poses_are_rigid_and_aim_at_the_object():
    key = jax.random.key(0)
    for k in jax.random.split(key, 8):
        T = np.asarray(random_wrist_pose(k, jnp.array([0.1, 0.0, 0.0])))
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-5)
        assert abs(np.linalg.det(T[:3, :3]) - 1) < 1e-5
        assert abs(np.linalg.norm(T[:3, 3] - [0.1, 0, 0]) - 0.4) < 1e-5   # on the 2 s_obj_max sphere
        to_obj = np.array([0.1, 0, 0]) - T[:3, 3]
        cos = to_obj @ T[:3, 2] / np.linalg.norm(to_obj)
        assert cos > 0.97          # approach axis points at the object (aim noise: 2 cm at 40 cm)
    empty = empty_cloud(16)
    T = np.asarray(cone_wrist_pose(key, empty, cone_directions(64), jnp.zeros(3)))
    assert abs(np.linalg.norm(T[:3, 3]) - 0.4) < 1e-5        # on the 2 s_obj_max sphere
    cloud = _cloud(np.array([[0.0, 0.0, -0.01], [0.01, 0.0, -0.01], [0.0, 0.01, -0.01]]))
    T = np.asarray(cone_wrist_pose(key, cloud, cone_directions(256), jnp.zeros(3)))
    assert T[2, 3] > 0.3 and T[2, 2] < -0.9                  # above the explored patch, looking down


def test_widest_cone_ties_are_drawn_within_the_tolerance(rng):
    # a flat cloud (one face of a box): the cones on its two sides are equally wide, and the
    # plain rule takes the same side every time
    xy = rng.uniform(-0.03, 0.03, (600, 2))
    cloud = _cloud(np.c_[xy, np.zeros(len(xy))])
    dirs = cone_directions(512)
    tie = 0.1
    draw = jax.jit(jax.vmap(lambda k: widest_cone(cloud, dirs, k, tie)))
    axes, halves, _ = draw(jax.random.split(jax.random.key(3), 64))
    # oracle: every direction's half-angle in float64 from the same vertex
    kept = np.asarray(cloud.points)[np.asarray(cloud.mask)]
    w = np.asarray(cloud.count)[np.asarray(cloud.mask)]
    v = kept - (kept * w[:, None]).sum(0) / w.sum()
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    ang = np.arccos(np.clip(np.asarray(dirs, np.float64) @ v.T, -1, 1)).min(1)
    assert (np.asarray(halves) >= ang.max() - tie - 1e-4).all()
    z = np.asarray(axes)[:, 2]
    assert (z > 0.9).any() and (z < -0.9).any()               # both sides of the face are drawn
    # without a key the widest alone, as before
    axis, half, _ = jax.jit(widest_cone)(cloud, dirs)
    np.testing.assert_allclose(axis, np.asarray(dirs)[int(np.argmax(ang))], atol=1e-6)
    # a draw equals the same key's single call
    a1, _, _ = jax.jit(lambda k: widest_cone(cloud, dirs, k, tie))(jax.random.split(jax.random.key(3), 64)[5])
    np.testing.assert_allclose(np.asarray(axes)[5], a1, atol=1e-6)
