"""ICP (point-to-plane, or point-to-point) of one hypothesis against its database object, through the distance field.

One call refines one (obj, T_world_obj); ``jax.vmap`` it over particles. Correspondences are the
nearest database fine-cloud points from :func:`~tactile_jax.field_nearest` (the K closest points
stored at the 8 surrounding field nodes), pairs farther than ``d_max`` are rejected, and each
iteration solves a weighted closed-form Kabsch. The loop is a ``lax.while_loop`` that stops when a
step changes the pose by less than ``tol`` (m, and rad) or after ``max_iter`` iterations.

"Role of ICP" (§4.4.4): a particle stands for a region around its pose, so the total change ICP
may make is limited (``max_translation``, ``max_rotation``) and the refined particle stays in the
vicinity of the original one.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..geometry.distance_field import DistanceField, field_nearest
from ..geometry.se3 import clamp_change, inverse, kabsch, make_pose, rotation_angle, so3_exp, transform


class ICPInfo(NamedTuple):
    """iterations: () used; converged: () bool; rms: () RMS distance (m) of the kept pairs at the
    last iteration; inliers: () number of kept pairs."""

    iterations: jax.Array
    converged: jax.Array
    rms: jax.Array
    inliers: jax.Array


def _point_to_plane_step(p, q, n, w):
    """The small-motion rigid D (4, 4) minimising Σ w ((D p − q) · n)² (one Gauss-Newton step)."""
    a = jnp.concatenate([jnp.cross(p, n), n], -1)                        # (C, 6)
    b = jnp.sum((q - p) * n, -1)                                          # (C,)
    A = jnp.einsum("c,ci,cj->ij", w, a, a) + 1e-9 * jnp.eye(6, dtype=p.dtype)
    x = jnp.linalg.solve(A, jnp.einsum("c,ci,c->i", w, a, b))
    # fewer than 6 pairs leave A rank-deficient: no step rather than an arbitrary (or inf) one
    ok = (jnp.sum(w > 0) >= 6) & jnp.all(jnp.isfinite(x))
    x = jnp.where(ok, x, 0.0)
    return make_pose(so3_exp(x[:3]), x[3:])


def icp(fields: DistanceField, fine_points: jax.Array, obj: jax.Array, T_world_obj: jax.Array,
        points: jax.Array, mask: jax.Array, fine_normals: jax.Array | None = None,
        max_iter: int = 30, d_max: float = 0.03,
        tol: float = 1e-5, max_translation: float = 0.03, max_rotation: float = 0.2618
        ) -> tuple[jax.Array, ICPInfo]:
    """Refine ``T_world_obj`` (4, 4) so that ``points`` (C, 3, world; ``mask`` (C,)) lie on the
    database cloud of ``obj``.

    Args:
      fields: the database's stacked distance fields; fine_points: (O, Nf, 3) their clouds.
      fine_normals: (O, Nf, 3) the clouds' normals: with them each step is point-to-plane
        (a Gauss-Newton step on the linearised rotation; converges in far fewer iterations),
        without them point-to-point (Kabsch).
      max_translation, max_rotation: limits (m, rad) on the total change of the object pose,
        measured in the object frame (defaults: 3 cm and 15°, three σ of the motion noise).

    Returns:
      The refined pose (4, 4) and :class:`ICPInfo`.
    """
    T0 = T_world_obj

    def correspond(T):
        p_obj = transform(inverse(T), points)
        d, idx = jax.vmap(lambda p: field_nearest(fields, fine_points, p, obj))(p_obj)
        w = mask & (d < d_max)
        return p_obj, fine_points[obj, idx], idx, w

    def body(state):
        T, it, _ = state
        p_obj, q_obj, idx, w = correspond(T)
        wf = w.astype(points.dtype)
        if fine_normals is None:
            D = kabsch(p_obj, q_obj, wf)                         # moves the cloud onto the object
        else:
            D = _point_to_plane_step(p_obj, q_obj, fine_normals[obj, idx], wf)
        T_new = clamp_change(T @ inverse(D), T0, max_translation, max_rotation)
        step = inverse(T) @ T_new
        small = (jnp.linalg.norm(step[:3, 3]) < tol) & (rotation_angle(step[:3, :3]) < tol)
        return T_new, it + 1, small

    def cond(state):
        _, it, done = state
        return (it < max_iter) & ~done

    T, it, done = jax.lax.while_loop(cond, body, (T0, jnp.asarray(0), jnp.asarray(False)))
    p_obj, q_obj, _, w = correspond(T)
    d = jnp.linalg.norm(p_obj - q_obj, axis=-1)
    n = jnp.sum(w)
    rms = jnp.sqrt(jnp.sum(jnp.where(w, d * d, 0.0)) / jnp.maximum(n, 1))
    return T, ICPInfo(it, done, rms, n)
