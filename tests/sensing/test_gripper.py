from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from tactile_jax.sensing import PAD_72, PAD_324, Gripper
from tactile_jax.sensing.gripper import MJCF_PATH


@pytest.mark.parametrize("method", ["kinematics", "kinematics_mjx"])
def test_kinematics_matches_mujoco_and_vmap(rng, method):
    """Both the chain the simulation uses and mjx.kinematics equal MuJoCo C's mj_kinematics."""
    g = Gripper()
    kin = getattr(g, method)
    lo, hi = g.joint_range[:, 0], g.joint_range[:, 1]
    q = rng.uniform(lo, hi, (16, 6))
    batched = jax.jit(jax.vmap(kin))(jnp.asarray(q, jnp.float32))
    d = mujoco.MjData(g.mj_model)
    for k in range(16):
        d.qpos[:] = q[k]
        mujoco.mj_kinematics(g.mj_model, d)
        np.testing.assert_allclose(batched[1][k], d.site_xpos[g.pad_site_ids], atol=2e-6)
        np.testing.assert_allclose(np.asarray(batched[0][k]).reshape(6, 9), d.site_xmat[g.pad_site_ids], atol=2e-6)
        np.testing.assert_allclose(batched[3][k], d.geom_xpos[g.link_geom_ids], atol=2e-6)
        np.testing.assert_allclose(np.asarray(batched[2][k]).reshape(6, 9), d.geom_xmat[g.link_geom_ids], atol=2e-6)
    single = kin(jnp.asarray(q[3], jnp.float32))
    for a, b in zip(single, batched):
        np.testing.assert_allclose(a, b[3], atol=1e-6)
    R = np.asarray(batched[0])
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-5)


def test_open_hand_geometry():
    g = Gripper()
    pad_R, pad_t, _, _ = g.kinematics(jnp.zeros(6))
    # straight fingers: every pad normal points at the approach axis, pads face the grasp centre
    radial = np.asarray(pad_t)[:, :2] / np.linalg.norm(np.asarray(pad_t)[:, :2], axis=1, keepdims=True)
    np.testing.assert_allclose(np.asarray(pad_R)[:, :2, 2], -radial, atol=1e-6)
    np.testing.assert_allclose(np.asarray(pad_R)[:, :, 0], np.tile([0, 0, 1.0], (6, 1)), atol=1e-6)
    assert np.degrees(g.joint_range[0]).round().tolist() == [-20, 95]
    assert np.degrees(g.joint_range[1]).round().tolist() == [0, 100]


def test_pad_layouts():
    assert PAD_72.n_sensels == 72 and PAD_324.n_sensels == 324
    for pad in (PAD_72, PAD_324):
        xy = pad.sensel_xy()
        assert xy.shape == (pad.n_sensels, 2)
        assert np.abs(xy[:, 0]).max() < 0.03 and np.abs(xy[:, 1]).max() < 0.015
        assert len(np.unique(xy, axis=0)) == pad.n_sensels
    assert Gripper(PAD_324).sensels_pad().shape == (324, 3)


def test_chain_kinematics_is_a_fraction_of_the_mjx_program():
    """Why the simulation uses the chain: its program is far smaller than mjx.kinematics'."""
    g = Gripper()
    size = lambda f: jax.jit(f).lower(jnp.zeros(6)).as_text().count("\n")
    assert size(g.kinematics) * 5 < size(g.kinematics_mjx)


def test_a_model_with_a_slide_joint_is_refused(tmp_path):
    xml = tmp_path / "slide.xml"
    xml.write_text(Path(MJCF_PATH).read_text().replace('name="middle_distal" type="hinge"',
                                                       'name="middle_distal" type="slide"'))
    with pytest.raises(ValueError, match=r"slide\.xml: joint 1 is not a hinge"):
        Gripper(mjcf=xml)


def test_a_mismatched_mujoco_mjx_pair_is_named(monkeypatch):
    """mujoco-mjx reads MjModel fields by name: a newer mujoco without one of them (mujoco 4.1
    under mujoco-mjx 3.17 lacks ``geom_solmix``) stops with both versions named."""
    from importlib.metadata import version

    from tactile_jax.sensing import gripper as g

    class _Mjx:
        @staticmethod
        def put_model(m):
            raise AttributeError("'mujoco._structs.MjModel' object has no attribute 'geom_solmix'")

    monkeypatch.setattr(g, "_import_mjx", lambda: _Mjx)
    with pytest.raises(RuntimeError, match=r"mujoco .* and mujoco-mjx .* do not fit together") as e:
        Gripper(PAD_72)
    assert version("mujoco") in str(e.value) and version("mujoco-mjx") in str(e.value)
    assert "geom_solmix" in str(e.value)
