"""Rigid transforms, once for the whole library (sensing, exploration, estimation): closed-form
weighted Kabsch (Horn's quaternion method), the SO(3) exponential and logarithm, pose
composition, inverse and application, and the clamping of pose changes.

Poses are (4, 4) homogeneous matrices; ``T_a_b`` maps points of frame b into frame a.

Kabsch without an SVD: Horn's 4 × 4 symmetric matrix N has the optimal rotation's quaternion
as its dominant eigenvector. Batched 3 × 3 SVDs are slow on GPUs; here the eigenvector comes
from repeated squaring of N + s·I (s ≥ its spectral radius, so the shifted matrix is PSD and
its dominant eigenvector is N's largest-eigenvalue one), which is a handful of 4 × 4 matmuls,
then two Rayleigh power steps. Always a proper rotation (det = +1), never a reflection.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def quat_to_matrix(q: jax.Array) -> jax.Array:
    """(3, 3) rotation of a unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _dominant_eigenvector(N: jax.Array, n_squarings: int) -> jax.Array:
    s = jnp.sqrt(jnp.sum(N * N)) + 1e-30
    M = N / s + jnp.eye(4, dtype=N.dtype)          # eigenvalues in [0, 2], same eigenvectors

    def square(_, M):
        M = M @ M
        return M / (jnp.max(jnp.abs(M)) + 1e-30)

    M = jax.lax.fori_loop(0, n_squarings, square, M)
    v = M[:, jnp.argmax(jnp.sum(M * M, 0))]       # any column with weight on the top eigenvector
    A = N / s + jnp.eye(4, dtype=N.dtype)
    for _ in range(2):
        v = A @ v
        v = v / (jnp.linalg.norm(v) + 1e-30)
    return v


def kabsch(src: jax.Array, dst: jax.Array, weights: jax.Array | None = None,
           n_squarings: int = 12) -> jax.Array:
    """The rigid T (4, 4) minimising Σ w_i |R src_i + t − dst_i|² (closed form, Horn 1987).

    Args:
      src, dst: (N, 3) corresponding points. weights: (N,) non-negative (0 masks a pair);
        all zero gives the identity.
    """
    w = jnp.ones(src.shape[0], src.dtype) if weights is None else weights.astype(src.dtype)
    wsum = jnp.sum(w)
    ok = wsum > 0
    wn = w / jnp.where(ok, wsum, 1.0)
    cs, cd = wn @ src, wn @ dst
    a, b = src - cs, dst - cd
    S = jnp.einsum("n,ni,nj->ij", wn, a, b)                     # S_ij = Σ w a_i b_j
    sxx, sxy, sxz = S[0]
    syx, syy, syz = S[1]
    szx, szy, szz = S[2]
    N = jnp.array([
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz]])
    q = _dominant_eigenvector(N, n_squarings)
    R = jnp.where(ok, quat_to_matrix(q), jnp.eye(3, dtype=src.dtype))
    t = jnp.where(ok, cd - R @ cs, jnp.zeros(3, src.dtype))
    return make_pose(R, t)


def make_pose(R: jax.Array, t: jax.Array) -> jax.Array:
    return jnp.eye(4, dtype=R.dtype).at[:3, :3].set(R).at[:3, 3].set(t)


def inverse(T: jax.Array) -> jax.Array:
    R, t = T[:3, :3], T[:3, 3]
    return make_pose(R.T, -R.T @ t)


def transform(T: jax.Array, p: jax.Array) -> jax.Array:
    """Points p (..., 3) mapped by T."""
    return p @ T[:3, :3].T + T[:3, 3]


def frame_from_z(z: jax.Array, x_hint: jax.Array) -> jax.Array:
    """Right-handed frame with z axis ``z`` and x as close to ``x_hint`` as possible."""
    z = z / jnp.maximum(jnp.linalg.norm(z), 1e-12)
    x = x_hint - jnp.dot(x_hint, z) * z
    alt = jnp.where(jnp.abs(z[0]) < 0.9, jnp.array([1.0, 0, 0]), jnp.array([0, 1.0, 0]))
    alt = alt - jnp.dot(alt, z) * z
    nx = jnp.linalg.norm(x)
    x = jnp.where(nx > 1e-6, x / jnp.where(nx > 1e-6, nx, 1.0), alt / jnp.linalg.norm(alt))
    return jnp.stack([x, jnp.cross(z, x), z], 1)


def frame_from_z_unit(z: jax.Array, x_hint: jax.Array) -> jax.Array:
    """(3, 3) rotation with the unit z axis ``z`` and x axis the part of ``x_hint`` orthogonal to
    it (a fallback axis when they are parallel). :func:`frame_from_z` for a ``z`` known to be
    unit: it skips the normalisation of z, and pad-first grasp planning
    (:mod:`tactile_jax.exploration.surface_grasp`) is drawn through this one, so the recorded
    runs keep their bits."""
    x = x_hint - jnp.dot(x_hint, z) * z
    alt = jnp.where(jnp.abs(z[0]) < 0.9, jnp.array([1.0, 0, 0]), jnp.array([0, 1.0, 0]))
    ok = jnp.linalg.norm(x) > 1e-6
    x = jnp.where(ok, x, jnp.cross(alt, z))
    x = x / jnp.linalg.norm(x)
    return jnp.stack([x, jnp.cross(z, x), z], 1)


def hat(w: jax.Array) -> jax.Array:
    return jnp.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]], dtype=w.dtype)


def so3_exp(w: jax.Array) -> jax.Array:
    """Rotation (3, 3) of the rotation vector w (rad); exact and finite at w = 0."""
    th2 = jnp.sum(w * w)
    small = th2 < 1e-12
    th = jnp.sqrt(jnp.where(small, 1.0, th2))
    a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / jnp.where(small, 1.0, th2))
    K = hat(w)
    return jnp.eye(3, dtype=w.dtype) + a * K + b * (K @ K)


def se3_exp_unit_axis(w: jax.Array, v: jax.Array) -> jax.Array:
    """(4, 4) pose from a rotation vector w and a translation v (small-error model).

    Rodrigues' formula through the unit axis (a 1e-30 guard instead of :func:`so3_exp`'s series
    at 0). It agrees with ``make_pose(so3_exp(w), v)`` to float32 rounding; every simulated
    grasp's end-effector error is drawn through this one (:func:`tactile_jax.measure`), so
    replacing it would change the bits of every recorded run without changing what is simulated."""
    th = jnp.sqrt(jnp.sum(w * w) + 1e-30)
    k = w / th
    K = jnp.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = jnp.eye(3) + jnp.sin(th) * K + (1 - jnp.cos(th)) * K @ K
    return jnp.eye(4).at[:3, :3].set(R).at[:3, 3].set(v)


def so3_log(R: jax.Array) -> jax.Array:
    """Rotation vector (3,) of R, for angles in [0, π] (double-where safe at 0 and at π).

    Near π the antisymmetric part of R vanishes and carries no axis, so the axis is read from the
    symmetric part instead: (R + Rᵀ)/2 − cos θ · I = (1 − cos θ) a aᵀ, taking the column with the
    largest diagonal entry, and its sign from the antisymmetric part where that still has one.
    """
    c = jnp.clip((jnp.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    v = jnp.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])      # 2 sin θ · a
    v2 = jnp.sum(v * v)
    nv = jnp.sqrt(jnp.where(v2 > 1e-30, v2, 1.0)) * (v2 > 1e-30)
    th = jnp.arctan2(0.5 * nv, c)              # better conditioned than arccos near 0 and π
    small = th < 1e-4
    near_pi = th > jnp.pi - 1e-2
    s = jnp.sin(jnp.where(small | near_pi, 1.0, th))
    scale = jnp.where(small, 0.5 + th * th / 12.0, th / (2.0 * s))
    # near π: the axis from the symmetric part
    M = 0.5 * (R + R.T) - c * jnp.eye(3, dtype=R.dtype)
    k = jnp.argmax(jnp.diagonal(M))
    col = M[:, k]
    a = col / jnp.sqrt(jnp.maximum(jnp.sum(col * col), 1e-30))
    a = a * jnp.where(jnp.dot(a, v) < 0, -1.0, 1.0)
    return jnp.where(near_pi, th * a, scale * v)


def rotation_angle(R: jax.Array) -> jax.Array:
    """() angle (rad) of the rotation R."""
    return jnp.arccos(jnp.clip((jnp.trace(R) - 1.0) / 2.0, -1.0, 1.0))


def clamp_change(T_new: jax.Array, T_ref: jax.Array, max_translation: float,
                 max_rotation: float) -> jax.Array:
    """T_new moved back towards T_ref so that the change T_ref⁻¹ T_new has a rotation of at most
    ``max_rotation`` (rad) and a translation of at most ``max_translation`` (m)."""
    D = inverse(T_ref) @ T_new
    w = so3_log(D[:3, :3])
    th = jnp.sqrt(jnp.sum(w * w) + 1e-30)
    w = w * jnp.minimum(1.0, max_rotation / th)
    t = D[:3, 3]
    n = jnp.sqrt(jnp.sum(t * t) + 1e-30)
    t = t * jnp.minimum(1.0, max_translation / n)
    return T_ref @ make_pose(so3_exp(w), t)


def check_pose(T, name: str = "T", tol: float = 1e-3) -> None:
    """Refuse a concrete pose that is not a rigid transform, naming ``name``: a (4, 4) matrix
    with finite entries, an orthonormal rotation block of determinant +1 (within ``tol``) and
    the last row (0, 0, 0, 1). A scaled, sheared or reflected matrix would change the geometry
    the simulator senses without a word; NaN entries read as "no contact". A traced pose
    (inside jit or vmap) cannot be checked here and passes: check it where it is made."""
    import numpy as np
    if isinstance(T, jax.core.Tracer):
        return
    a = np.asarray(T, np.float64)
    if a.shape != (4, 4):
        raise ValueError(f"{name}: a pose must be a (4, 4) matrix, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: the pose has non-finite entries (NaN or inf): {a.tolist()}")
    R = a[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > tol or np.linalg.det(R) < 0:
        raise ValueError(f"{name}: the rotation block is not a rotation (|RᵀR − I| = {err:.3g}, "
                         f"det = {np.linalg.det(R):.3g}); a pose must be rigid: no scale, shear or "
                         "reflection (scale the mesh instead, e.g. LoadOptions(scale=...))")
    if np.abs(a[3] - np.array([0, 0, 0, 1])).max() > tol:
        raise ValueError(f"{name}: the last row of a pose must be (0, 0, 0, 1), got {a[3].tolist()}")
