"""The SeeGrip-like three-finger gripper: MJCF model, MJX batched kinematics, tactile pads.

The model (``gripper.xml``) is expressed in the wrist (EEF) frame: the arm is abstracted away and
the wrist pose ``T_world_eef`` is an input of every sensing function (eq. 3's ``T_EEF(Θ_arm)``).
MJX holds the model and provides the reference finger kinematics ``T_eef_pad(Θ_finger)``
(:meth:`Gripper.kinematics_mjx`). The simulation uses :meth:`Gripper.kinematics`, the same forward
kinematics as a product of the model's fixed body transforms and hinge rotations (read from the
compiled model, so it is exact for any hinge-only tree, and tested equal to ``mjx.kinematics``).
Why: ``mjx.kinematics`` is generic tree code of about 3,700 HLO operations per call, and one run
step calls kinematics about a dozen times (approach, closing, swept volume, planning), which made
it 40 % of a run's program and of its compile time; the chain is about 20 times smaller.
Contacts and tactile images are computed in JAX against the objects' true geometry (MJX collides
meshes only as convex hulls and its tactile sensors return zeros).

Joint order (qpos): middle proximal, middle distal, left proximal, left distal, right proximal,
right distal. Pad order follows the joints. Pad frame: x along the link, y across, z the pad
normal pointing into the grasp, origin at the pad base's centre; the foam (4 mm) lies on z ≥ 0.
"""

from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

MJCF_PATH = Path(__file__).with_name("gripper.xml")
FINGERS = ("middle", "left", "right")
LINKS = tuple(f"{f}_{l}" for f in FINGERS for l in ("proximal", "distal"))


def _import_mjx():
    # mujoco.mjx prints a notice about its optional Warp backend on import; keep the CLI quiet.
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        from mujoco import mjx
    return mjx


def _put_mjx_model(mj_model):
    """``mjx.put_model`` with a clear error when mujoco and mujoco-mjx come from different releases."""
    mjx = _import_mjx()
    try:
        return mjx.put_model(mj_model)
    except AttributeError as e:
        from importlib.metadata import PackageNotFoundError, version

        def _v(name):
            try:
                return version(name)
            except PackageNotFoundError:
                return "not installed"

        raise RuntimeError(
            f"mujoco {_v('mujoco')} and mujoco-mjx {_v('mujoco-mjx')} do not fit together ({e}); "
            "install the pair that pyproject.toml pins: pip install -e . (or make install)") from e


@dataclass(frozen=True)
class PadSpec:
    """Tactile pad geometry. Sensels on a regular grid over the pad base.

    rows: sensels along the link (x); cols: across (y).
    size_x, size_y: pad base (m); the paper's pad is 6 × 3 cm. foam: foam thickness (m), 4 mm.
    """

    rows: int = 12
    cols: int = 6
    size_x: float = 0.06
    size_y: float = 0.03
    foam: float = 0.004

    @property
    def n_sensels(self) -> int:
        return self.rows * self.cols

    def sensel_xy(self) -> np.ndarray:
        """(rows·cols, 2) sensel centres in the pad frame, row-major (x slow, y fast)."""
        x = (np.arange(self.rows) + 0.5) / self.rows * self.size_x - self.size_x / 2
        y = (np.arange(self.cols) + 0.5) / self.cols * self.size_y - self.size_y / 2
        return np.stack(np.meshgrid(x, y, indexing="ij"), -1).reshape(-1, 2)


PAD_72 = PadSpec(12, 6)        # the hardware pad of the paper (4-5 mm pitch)
PAD_324 = PadSpec(27, 12)      # the high-resolution pad for edge following


class Gripper:
    """The gripper model with its pads. Static: build once, close over it in jitted code."""

    def __init__(self, pad: PadSpec = PAD_72, mjcf: str | os.PathLike = MJCF_PATH):
        self.pad = pad
        self.mj_model = mujoco.MjModel.from_xml_path(str(mjcf))
        m = self.mj_model
        if m.nq != 6:
            raise ValueError(f"{mjcf}: expected 6 finger joints, found nq={m.nq}")
        name = lambda t, i: mujoco.mj_id2name(m, t, i)
        self.pad_site_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{l}_pad") for l in LINKS])
        self.link_geom_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{l}_link") for l in LINKS])
        if (self.pad_site_ids < 0).any() or (self.link_geom_ids < 0).any():
            raise ValueError(f"{mjcf}: missing pad sites or link geoms for {LINKS}")
        self.joint_range = np.asarray(m.jnt_range, np.float64)              # (6, 2) radians
        self.q_open = np.where(np.arange(6) % 2 == 0, self.joint_range[:, 0], 0.0)
        self.link_half_size = np.asarray(m.geom_size[self.link_geom_ids], np.float64)   # (6, 3)
        self.palm_geom_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "palm")
        self.names = [name(mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]

        # put on the device now, outside any trace (a lazy put inside jit would leak tracers)
        self.mjx_model = _put_mjx_model(self.mj_model)
        self._chain = _Chain.from_model(m, mjcf, self.pad_site_ids, self.link_geom_ids)

    def kinematics(self, q: jax.Array):
        """Forward kinematics of one configuration q (6,) in the EEF frame.

        Returns ``(pad_R, pad_t, link_R, link_t)``: rotations (6, 3, 3) and positions (6, 3) of the
        pad frames and of the link boxes (centre and axes; half sizes in ``link_half_size``).
        Equal to :meth:`kinematics_mjx` (to float rounding) at a fraction of its program size.
        """
        c = self._chain
        q = jnp.asarray(q, jnp.float32)
        # all hinge rotations at once (Rodrigues about each fixed joint axis)
        ang = (q[c.jnt_qadr] - c.qpos0[c.jnt_qadr])[:, None, None]
        R_jnt = np.eye(3, dtype=np.float32) + jnp.sin(ang) * c.jnt_K + (1.0 - jnp.cos(ang)) * c.jnt_K2
        R_w, t_w = [jnp.eye(3)], [jnp.zeros(3)]                 # body 0 is MuJoCo's world (EEF)
        for b in range(1, len(c.parent)):
            Rp, tp = R_w[c.parent[b]], t_w[c.parent[b]]
            R, t = Rp @ c.body_R[b], tp + Rp @ c.body_t[b]
            j = c.body_joint[b]
            if j >= 0:                                           # hinge about its anchor
                a = R @ c.jnt_pos[j]
                R = R @ R_jnt[j]
                t = t + a - R @ c.jnt_pos[j]
            R_w.append(R)
            t_w.append(t)

        def place(bodies, R_loc, t_loc):
            Rb = jnp.stack([R_w[b] for b in bodies])
            tb = jnp.stack([t_w[b] for b in bodies])
            return Rb @ R_loc, tb + jnp.einsum("kij,kj->ki", Rb, t_loc)

        pad_R, pad_t = place(c.site_body, c.site_R, c.site_t)
        link_R, link_t = place(c.geom_body, c.geom_R, c.geom_t)
        return pad_R, pad_t, link_R, link_t

    def kinematics_mjx(self, q: jax.Array):
        """:meth:`kinematics` through ``mjx.kinematics`` (the reference; same returns)."""
        mjx = _import_mjx()
        d = mjx.make_data(self.mjx_model).replace(qpos=jnp.asarray(q, jnp.float32))
        d = mjx.kinematics(self.mjx_model, d)
        s, g = self.pad_site_ids, self.link_geom_ids
        return (d.site_xmat[s].reshape(-1, 3, 3), d.site_xpos[s],
                d.geom_xmat[g].reshape(-1, 3, 3), d.geom_xpos[g])

    def sensels_pad(self) -> np.ndarray:
        """(n_sensels, 3) sensel base points in the pad frame (z = 0)."""
        xy = self.pad.sensel_xy()
        return np.c_[xy, np.zeros(len(xy))]

    def probes_link(self, n: int = 3) -> np.ndarray:
        """(P, 3) points on each link box's outer faces (back, tip, sides) in the box frame.

        Non-sensing contact (a link's back or tip touching the object) also stops a finger,
        as the finger's force-torque sensor would.
        """
        hx, hy, hz = 1.0, 1.0, 1.0
        u = np.linspace(-1, 1, n)
        a, b = np.meshgrid(u, u, indexing="ij")
        a, b = a.ravel(), b.ravel()
        faces = [np.c_[np.full_like(a, hx), a * hy, b * hz],          # back (+x)
                 np.c_[a * hx, b * hy, np.full_like(a, hz)],          # tip (+z)
                 np.c_[a * hx, np.full_like(a, hy), b * hz],          # sides
                 np.c_[a * hx, np.full_like(a, -hy), b * hz]]
        return np.concatenate(faces)


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], np.float32)


def _quat_R(q: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a MuJoCo quaternion (w, x, y, z), by MuJoCo's own conversion."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, np.float64))
    return R.reshape(3, 3)


@dataclass(frozen=True, eq=False)
class _Chain:
    """The compiled model's kinematic tree as numpy constants: per body its parent, fixed
    transform in the parent frame and hinge (or −1); the pad sites' and link geoms' bodies and
    local transforms (pad order). A hinge rotates by I + sin θ K + (1 − cos θ) K² (Rodrigues)."""

    parent: tuple
    body_R: np.ndarray
    body_t: np.ndarray
    body_joint: tuple
    jnt_K: np.ndarray
    jnt_K2: np.ndarray
    jnt_pos: np.ndarray
    jnt_qadr: np.ndarray
    qpos0: np.ndarray
    site_body: tuple
    site_R: np.ndarray
    site_t: np.ndarray
    geom_body: tuple
    geom_R: np.ndarray
    geom_t: np.ndarray

    @classmethod
    def from_model(cls, m, mjcf, sites: np.ndarray, geoms: np.ndarray) -> "_Chain":
        """From the compiled model ``m`` (of file ``mjcf``) with the pad site and link geom ids."""
        body_joint = [-1] * m.nbody
        for j in range(m.njnt):
            if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"{mjcf}: joint {j} is not a hinge; the gripper model has hinges only")
            b = int(m.jnt_bodyid[j])
            if body_joint[b] >= 0:
                raise ValueError(f"{mjcf}: body {b} has several joints; one hinge per body is supported")
            body_joint[b] = j
        f32 = lambda a: np.asarray(a, np.float32)
        K = f32([_skew(a / np.linalg.norm(a)) for a in m.jnt_axis])           # (J, 3, 3) axis cross matrices
        return cls(tuple(int(p) for p in m.body_parentid), f32([_quat_R(q) for q in m.body_quat]),
                   f32(m.body_pos), tuple(body_joint), K, K @ K, f32(m.jnt_pos),
                   np.asarray(m.jnt_qposadr, np.int32), f32(m.qpos0),
                   tuple(int(m.site_bodyid[i]) for i in sites), f32([_quat_R(m.site_quat[i]) for i in sites]),
                   f32(m.site_pos[sites]),
                   tuple(int(m.geom_bodyid[i]) for i in geoms), f32([_quat_R(m.geom_quat[i]) for i in geoms]),
                   f32(m.geom_pos[geoms]))

