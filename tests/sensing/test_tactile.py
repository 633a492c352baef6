import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

import tactile_jax as tj
from tactile_jax.exploration import random_wrist_pose
from tactile_jax.objects import load_mesh
from tactile_jax.sensing import (GROUND, UNDERWATER, Gripper, approach, build_true_geometry,
                                 close_fingers, contact_points_pad, contact_points_world,
                                 read_pads, signal)

FOAM = 0.004


def test_sensor_model_inverts_the_signal_in_the_rising_range():
    prof = GROUND.noiseless()
    c = jnp.linspace(0, 0.8 * FOAM, 33)[None].repeat(6, 0)
    e = read_pads(jax.random.key(0), c, prof, FOAM)
    xy = jnp.zeros((33, 2))
    p, valid = contact_points_pad(jax.random.key(1), e, xy, prof, FOAM)
    np.testing.assert_array_equal(np.asarray(valid), np.asarray(e > 0.1 * prof.gain))
    h = np.asarray(p[..., 2])[np.asarray(valid)]
    np.testing.assert_allclose(h, (FOAM - np.asarray(c))[np.asarray(valid)], atol=1e-9)
    # the drop after 80 % (Fig. 5) and the weaker underwater signal
    s = signal(jnp.array([0.5, 0.8, 0.9, 1.0]) * FOAM, GROUND, FOAM)
    assert float(s[1]) == pytest.approx(1.0) and float(s[2]) < 1.0 and float(s[3]) < float(s[2])
    assert float(signal(jnp.array(0.002), UNDERWATER, FOAM)) == pytest.approx(0.5 * 0.002 / 0.0032)
    # underwater: 0.5 mm of compression is still detected, only the middle distal pad reports
    e_uw = read_pads(jax.random.key(0), jnp.full((6, 4), 0.0005), UNDERWATER.noiseless(), FOAM)
    assert bool((e_uw[1] > 0.1 * UNDERWATER.gain).all()) and np.abs(np.asarray(e_uw)[[0, 2, 3, 4, 5]]).max() == 0


def test_noise_is_applied_and_keyed():
    c = jnp.full((6, 72), 0.001)
    a = read_pads(jax.random.key(0), c, GROUND, FOAM)
    b = read_pads(jax.random.key(0), c, GROUND, FOAM)
    d = read_pads(jax.random.key(1), c, GROUND, FOAM)
    np.testing.assert_array_equal(a, b)
    assert float(jnp.abs(a - d).max()) > 0
    assert float(jnp.std(a - signal(c, GROUND, FOAM))) == pytest.approx(0.01, rel=0.2)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Eight catalog objects and two open meshes as a user folder gives them: a tray (a box
    without its top) and a double-sided box (every triangle once per side, as some exports
    write them), both through the mesh loader."""
    names = ["sphere", "cuboid", "teapot", "nut", "mug", "wrench", "torus", "martini_glass"]
    meshes = [tj.make_object(n) for n in names]
    d = tmp_path_factory.mktemp("open_meshes")
    tray = trimesh.creation.box((0.12, 0.09, 0.06))
    tray.update_faces(tray.face_normals[:, 2] < 0.5)                    # no top: open, not watertight
    tray.export(d / "tray.obj")
    box = trimesh.creation.box((0.08, 0.06, 0.1))
    trimesh.Trimesh(box.vertices, np.concatenate([box.faces, box.faces[:, ::-1]]), process=False).export(
        d / "double_sided_box.obj")
    for n in ("tray", "double_sided_box"):
        names.append(n)
        meshes.append(load_mesh(d / f"{n}.obj"))
    assert not meshes[-2].is_watertight and meshes[-1].is_watertight
    return names, meshes, build_true_geometry(meshes), Gripper()


def _grasp_fn(gripper, geom, prof):
    """Random palm-first grasps, vmapped over (key, object), jitted once; the true geometry is an
    argument, not constants folded into the program (a shorter compile)."""
    sensel_xy = jnp.asarray(gripper.pad.sensel_xy(), jnp.float32)

    @chex.assert_max_traces(n=1)
    def one(geom, key, obj):
        k_pose, k_read, k_model = jax.random.split(key, 3)
        T_obj = jnp.eye(4)
        T_eef = random_wrist_pose(k_pose, jnp.zeros(3))
        T_eef, touched = approach(gripper, geom, obj, T_obj, T_eef, travel=0.45)
        g = close_fingers(gripper, geom, obj, T_obj, T_eef)
        e = read_pads(k_read, g.compression, prof, FOAM)
        p, v = contact_points_pad(k_model, e, sensel_xy, prof, FOAM)
        return contact_points_world(p, g.pad_R, g.pad_t), v, touched, g

    return functools.partial(jax.jit(jax.vmap(one, in_axes=(None, 0, 0))), geom)


def test_grasps_compression_matches_trimesh_and_contacts_lie_on_surface(world):
    names, meshes, geom, gripper = world
    chex.clear_trace_counter()
    run = _grasp_fn(gripper, geom, GROUND.noiseless())
    n = 60
    keys = jax.random.split(jax.random.key(7), n)
    objs = jnp.arange(n) % len(names)
    pw, valid, touched, g = run(keys, objs)
    pw, valid = np.asarray(pw), np.asarray(valid)
    assert bool(np.asarray(touched).all())
    rate = valid.reshape(n, -1).any(1).mean()
    print(f"\nrandom grasps with contact (ground, noise off): {rate:.3f}")
    assert rate >= 0.8      # regression bound; the >= 90 % target belongs to the exploration work
    sensels = gripper.sensels_pad()
    for k in range(n):
        mesh = meshes[int(objs[k])]
        # acceptance: compression agrees with trimesh ray casting within 0.2 mm
        R, t = np.asarray(g.pad_R[k]), np.asarray(g.pad_t[k])
        base = np.einsum("lij,nj->lni", R, sensels) + t[:, None]
        normal = np.repeat(R[:, :, 2], len(sensels), 0)
        ref = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
        loc, ray, _ = ref.intersects_location(base.reshape(-1, 3), normal, multiple_hits=False)
        want = np.zeros(len(normal))
        if len(ray):
            want[ray] = np.clip(FOAM - np.linalg.norm(loc - base.reshape(-1, 3)[ray], axis=1), 0, FOAM)
        np.testing.assert_allclose(np.asarray(g.compression[k]).ravel(), want, atol=2e-4)
        # acceptance: noise off, every contact point within 0.5 mm of the true surface
        P = pw[k][valid[k]]
        if len(P):
            d = np.abs(trimesh.proximity.signed_distance(mesh, P))
            assert d.max() < 5e-4, (names[int(objs[k])], d.max())
    assert np.isfinite(np.asarray(g.compression)).all() and np.isfinite(pw).all()
    assert not bool(np.asarray(g.cull_overflow).any())
