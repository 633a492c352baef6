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


def same_grasp(grasp: jax.Array, dtype) -> jax.Array:
    """(C, C) 1 where points i and j belong to one grasp (``grasp`` (C,), −1: none, in no grasp):
    a product with it sums a per-point quantity over each point's grasp, so that no grasp count
    is static."""
    return ((grasp[:, None] == grasp[None, :]) & (grasp[:, None] >= 0)).astype(dtype)


def grasp_shifts(p_obj: jax.Array, q_obj: jax.Array, n_obj: jax.Array, w: jax.Array, grasp: jax.Array,
                 kappa) -> jax.Array:
    """Each grasp's MAP translation in the object frame, as a per-point array (C, 3): for grasp g
    (``grasp`` (C,), −1: none, never moved), t_g = (Σ n nᵀ + κ I)⁻¹ Σ n ((q − p) · n) over its
    points of weight ``w`` (C,) with correspondence q and normal n, the point-to-plane fit of a
    shifted patch under the Gaussian prior t_g ~ N(0, σ_wrist² I) and point noise σ_point,
    κ = σ_point² / σ_wrist². The grasps are compared point by point (a (C, C) same-grasp
    matrix, :func:`same_grasp`)."""
    dtype = p_obj.dtype
    wf = (w & (grasp >= 0)).astype(dtype)
    r = jnp.sum((q_obj - p_obj) * n_obj, -1)                              # point-to-plane residual
    same = same_grasp(grasp, dtype)
    A = (same @ (wf[:, None] * (n_obj[:, :, None] * n_obj[:, None, :]).reshape(-1, 9))).reshape(-1, 3, 3)
    A = A + kappa * jnp.eye(3, dtype=dtype)
    b = same @ (wf[:, None] * n_obj * r[:, None])                          # (C, 3)
    t = jnp.linalg.solve(A, b[..., None])[..., 0]                          # each point's grasp's shift
    return jnp.where(((grasp >= 0) & jnp.all(jnp.isfinite(t), -1))[:, None], t, 0.0)


def _point_to_plane_step_with_shifts(p, q, n, w, grasp, kappa):
    """The small-motion rigid D (4, 4) and each grasp's shift t_g (per point, (C, 3)) minimising
    Σ w ((D p + t_g − q) · n)² + κ Σ_g |t_g|², solved jointly: the shifts are eliminated per grasp
    (Schur complement), so the direction in which a common shift and the pose's translation
    trade off is settled by the prior in one step, where alternating the two would crawl along
    it. Grasp sums are taken point by point through :func:`same_grasp`."""
    dtype = p.dtype
    a = jnp.concatenate([jnp.cross(p, n), n], -1)                        # (C, 6)
    b = jnp.sum((q - p) * n, -1)                                          # (C,)
    wf = w.astype(dtype)
    in_g = grasp >= 0
    same = same_grasp(grasp, dtype)
    wg = wf * in_g
    per = jnp.concatenate([(wg[:, None, None] * a[:, :, None] * n[:, None, :]).reshape(-1, 18),
                           (wg[:, None, None] * n[:, :, None] * n[:, None, :]).reshape(-1, 9),
                           wg[:, None] * n * b[:, None]], -1)
    sums = same @ per                                                     # each point's grasp's sums
    H_xt = sums[:, :18].reshape(-1, 6, 3)
    H_tt = sums[:, 18:27].reshape(-1, 3, 3) + kappa * jnp.eye(3, dtype=dtype)
    g_t = sums[:, 27:]
    Hinv = jnp.linalg.inv(H_tt)                                           # (C, 3, 3), κ I keeps it regular
    # Σ over grasps of each grasp's term: every one of its n_g points carries 1 / n_g of it
    share = jnp.where(in_g, 1.0 / jnp.maximum(same @ in_g.astype(dtype), 1.0), 0.0)
    HxtHinv = jnp.einsum("cij,cjk->cik", H_xt, Hinv)
    S = (jnp.einsum("c,ci,cj->ij", wf, a, a) - jnp.einsum("c,cij,ckj->ik", share, HxtHinv, H_xt)
         + 1e-9 * jnp.eye(6, dtype=dtype))
    rhs = jnp.einsum("c,ci,c->i", wf, a, b) - jnp.einsum("c,cij,cj->i", share, HxtHinv, g_t)
    x = jnp.linalg.solve(S, rhs)
    ok = (jnp.sum(w > 0) >= 6) & jnp.all(jnp.isfinite(x))
    x = jnp.where(ok, x, 0.0)
    t = jnp.einsum("cij,cj->ci", Hinv, g_t - jnp.einsum("cij,i->cj", H_xt, x))
    t = jnp.where((in_g & jnp.all(jnp.isfinite(t), -1))[:, None], t, 0.0)
    return make_pose(so3_exp(x[:3]), x[3:]), t


def icp(fields: DistanceField, fine_points: jax.Array, obj: jax.Array, T_world_obj: jax.Array,
        points: jax.Array, mask: jax.Array, fine_normals: jax.Array | None = None,
        max_iter: int = 30, d_max: float = 0.03,
        tol: float = 1e-5, max_translation: float = 0.03, max_rotation: float = 0.2618,
        grasp: jax.Array | None = None, kappa=None) -> tuple[jax.Array, ICPInfo]:
    """Refine ``T_world_obj`` (4, 4) so that ``points`` (C, 3, world; ``mask`` (C,)) lie on the
    database cloud of ``obj``.

    Args:
      fields: the database's stacked distance fields; fine_points: (O, Nf, 3) their clouds.
      fine_normals: (O, Nf, 3) the clouds' normals: with them each step is point-to-plane
        (a Gauss-Newton step on the linearised rotation; converges in far fewer iterations),
        without them point-to-point (Kabsch).
      max_translation, max_rotation: limits (m, rad) on the total change of the object pose,
        measured in the object frame (defaults: 3 cm and 15°, three σ of the motion noise).
      grasp, kappa: with the points' grasp ids (C,) (−1: none) and κ = σ_point² / σ_wrist²,
        ICP also fits each grasp's wrist offset (an addition to the paper, for an arm whose every
        grasp carries its own error): every iteration takes correspondences at the shifted points
        and solves the pose step and the offsets together under the offsets' Gaussian prior
        (:func:`_point_to_plane_step_with_shifts`). Needs ``fine_normals``.

    Returns:
      The refined pose (4, 4) and :class:`ICPInfo` (rms and inliers of the shifted points).
    """
    T0 = T_world_obj
    if grasp is not None and (fine_normals is None or kappa is None):
        raise ValueError("icp: fitting wrist offsets (grasp=...) needs fine_normals and kappa")
    t0 = jnp.zeros_like(points)

    def correspond(T, t):
        p_obj = transform(inverse(T), points)
        d, idx = jax.vmap(lambda p: field_nearest(fields, fine_points, p, obj))(p_obj + t)
        w = mask & (d < d_max)
        return p_obj, fine_points[obj, idx], idx, w

    def body(state):
        T, t, it, _ = state
        p_obj, q_obj, idx, w = correspond(T, t)
        wf = w.astype(points.dtype)
        if fine_normals is None:
            D = kabsch(p_obj, q_obj, wf)                         # moves the cloud onto the object
        else:
            n_obj = fine_normals[obj, idx]
            if grasp is None:
                D = _point_to_plane_step(p_obj, q_obj, n_obj, wf)
            else:
                D, t = _point_to_plane_step_with_shifts(p_obj, q_obj, n_obj, wf, grasp, kappa)
        T_new = clamp_change(T @ inverse(D), T0, max_translation, max_rotation)
        step = inverse(T) @ T_new
        small = (jnp.linalg.norm(step[:3, 3]) < tol) & (rotation_angle(step[:3, :3]) < tol)
        return T_new, t, it + 1, small

    def cond(state):
        _, _, it, done = state
        return (it < max_iter) & ~done

    T, t, it, done = jax.lax.while_loop(cond, body, (T0, t0, jnp.asarray(0), jnp.asarray(False)))
    p_obj, q_obj, _, w = correspond(T, t)
    p_obj = p_obj + t
    d = jnp.linalg.norm(p_obj - q_obj, axis=-1)
    n = jnp.sum(w)
    rms = jnp.sqrt(jnp.sum(jnp.where(w, d * d, 0.0)) / jnp.maximum(n, 1))
    return T, ICPInfo(it, done, rms, n)
