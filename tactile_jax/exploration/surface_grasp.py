"""Pad-first grasp planning: steer one tactile pad onto a point of the object's surface.

The paper's data-collection grasps (§6.1.1-6.1.2) were made "by manually steering the gripper to
random positions on the object's surface and closing the grasp", and its coarse exploration
(§4.1.3) points "the normal vector of the middle finger's proximal tactile sensor" along the cone
axis. Both place a chosen *lead pad* against the surface rather than the palm. This module is the
simulated operator that does so:

1. a target point on the true surface (a random surface sample, or where a straight line meets the
   object) and the direction the lead pad should face;
2. ``n_candidates`` pre-grasps, vmapped: the lead finger's closing parameter s_c, the roll of the
   pad about its normal, an offset along the pad (and optionally a tilt, off by default) are drawn
   at random; the wrist pose puts the lead pad (at s_c) just short of the target, facing it;
3. the first candidate whose hand stays clear of the object (on the SDF) along the whole motion
   is kept (the least-penetrating one when none is clear): the open hand along the approach, from
   the start ``back`` metres behind the planned pose to it, and the lead finger closing to s_c
   there. The approach matters on a round object: the other fingers reach around it, so backing
   the hand away along the pad normal can draw them into the surface; a grasp planned from such
   a start stops at once with those pads inside the object and senses nothing;
4. the plan starts the wrist ``back`` metres away and approaches along the pad normal until first
   contact; Close Fingers then closes every finger.

The planner reads the simulator's true geometry, as the human operator used their eyes; the
estimators never see it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..geometry.raycast import ray_cast
from ..geometry.se3 import frame_from_z_unit
from ..geometry.vec import sq_distances
from ..sensing.gripper import Gripper
from ..sensing.contact import closing_q, hand_penetration
from ..sensing.world import TrueGeometry, object_triangles
from .cone import cone_target


class GraspPlan(NamedTuple):
    """Where a grasp starts and how the wrist moves (world frame, commanded).

    T_eef: (4, 4) commanded wrist start pose. axis_eef: (3,) unit approach direction in the
    wrist's frame. travel: () the longest approach (m). clear: () whether a collision-free
    pre-grasp was found (diagnostics).
    """

    T_eef: jax.Array
    axis_eef: jax.Array
    travel: jax.Array
    clear: jax.Array


def along_z(T_eef: jax.Array, travel: float) -> GraspPlan:
    """A palm-first plan: approach along the wrist's z axis from ``T_eef``."""
    return GraspPlan(T_eef, jnp.array([0.0, 0.0, 1.0]), jnp.asarray(travel, jnp.float32),
                     jnp.asarray(True))


def _rotate(v: jax.Array, axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rodrigues rotation of v about the unit ``axis``."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return v * c + jnp.cross(axis, v) * s + axis * jnp.dot(axis, v) * (1 - c)


def random_surface_targets(key: jax.Array, geom: TrueGeometry, obj: jax.Array,
                           T_world_obj: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    """``n`` random points of the true surface and their outward normals, (n, 3) world frame."""
    i = jax.random.randint(key, (n,), 0, geom.surface_points.shape[1])
    R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
    return geom.surface_points[obj, i] @ R.T + t, geom.surface_normals[obj, i] @ R.T


def line_surface_targets(geom: TrueGeometry, obj: jax.Array, T_world_obj: jax.Array,
                         origin: jax.Array, direction: jax.Array, n: int) -> jax.Array:
    """Where the ray ``origin + t · direction`` first meets the true surface, and the ``n − 1``
    surface samples nearest to that point (alternatives a steered pad can reach), (n, 3) world.

    A ray that misses (a torus seen through its hole) starts from the surface sample closest to
    the ray instead, so a straight approach along it still ends on the object.
    """
    R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
    o_obj, d_obj = R.T @ (origin - t), R.T @ direction
    hit_t, _ = ray_cast(object_triangles(geom, obj), o_obj, d_obj)
    pts = geom.surface_points[obj]
    rel = pts - o_obj
    along = jnp.maximum(rel @ d_obj, 0.0)
    off = jnp.sum((rel - along[:, None] * d_obj) ** 2, -1)
    closest = pts[jnp.argmin(off)]
    hit = jnp.isfinite(hit_t)
    p_obj = jnp.where(hit, o_obj + jnp.where(hit, hit_t, 0.0) * d_obj, closest)
    _, near = jax.lax.top_k(-sq_distances(p_obj[None], pts)[0], n - 1)
    cands = jnp.concatenate([p_obj[None], pts[near]])
    return cands @ R.T + t


def plan_pad_grasp(key: jax.Array, gripper: Gripper, geom: TrueGeometry, obj: jax.Array,
                   T_world_obj: jax.Array, p_world: jax.Array, facing_world: jax.Array,
                   lead_pad: int, s_range: tuple[float, float] = (0.1, 1.0),
                   max_tilt: float = 0.0, max_offset: float = 0.01, standoff: float = 0.003,
                   back: float = 0.01, n_path: int = 4, n_approach: int = 2) -> GraspPlan:
    """Plan a grasp whose ``lead_pad`` meets one of the targets ``p_world`` facing along
    ``facing_world``; the first candidate (in order) with a clear hand wins.

    Args:
      key: PRNG key of the candidate draws.
      p_world: (K, 3) candidate target surface points (K candidates, static).
      facing_world: (K, 3) unit directions the pad normal should point at each (into the object:
        minus the outward surface normal, or the motion direction).
      lead_pad: static pad index (0 middle proximal, 1 middle distal, ...).
      s_range: range of the lead finger's closing parameter at contact.
      max_tilt: largest tilt (rad) of the pad normal away from ``facing_world``. 0 by default: a
        pad tilted on the surface stops at the closing's compression on one edge (a line of 2-7
        sensels, no interior point for Batch RANSAC); facing it, the pad gives a patch
        (experiments/results/contact_rates.md: underwater, 8 → 23 sensels per touching grasp).
      max_offset: largest shift (m) of the target along the pad's length.
      standoff: gap (m) between the lead pad's foam and the target at the planned pose.
      back: how far (m) before the planned pose the approach starts, along the pad normal.
      n_path: samples of the lead finger's closing path checked for collisions.
      n_approach: samples of the open hand's approach checked for collisions (static), from the
        start to just before the planned pose (which the closing path's first sample checks).
    """
    finger = lead_pad // 2
    foam = gripper.pad.foam
    T_obj_world = jnp.linalg.inv(T_world_obj)
    p_all = p_world @ T_obj_world[:3, :3].T + T_obj_world[:3, 3]
    f_all = facing_world @ T_obj_world[:3, :3].T
    f_all = f_all / jnp.maximum(jnp.linalg.norm(f_all, axis=-1, keepdims=True), 1e-9)

    def candidate(k, p_obj, f_obj):
        k_s, k_roll, k_tilt_axis, k_tilt, k_off = jax.random.split(k, 5)
        s_c = jax.random.uniform(k_s, (), minval=s_range[0], maxval=s_range[1])
        s_lead = jnp.zeros(3).at[finger].set(s_c)
        q_c = closing_q(gripper, s_lead)
        pad_R, pad_t, _, _ = gripper.kinematics(q_c)
        R_eef_pad, t_eef_pad = pad_R[lead_pad], pad_t[lead_pad]
        # desired pad frame in the object: z towards the object, tilted; random roll about z
        tilt_axis = frame_from_z_unit(f_obj, jax.random.normal(k_tilt_axis, (3,)))[:, 0]
        z = _rotate(f_obj, tilt_axis, max_tilt * jnp.sqrt(jax.random.uniform(k_tilt)))
        roll = jax.random.uniform(k_roll, (), minval=0.0, maxval=2 * jnp.pi)
        R_obj_pad = frame_from_z_unit(z, _rotate(frame_from_z_unit(z, jnp.array([1.0, 0.3, 0.1]))[:, 0], z, roll))
        offset = jax.random.uniform(k_off, (), minval=-max_offset, maxval=max_offset)
        t_obj_pad = p_obj - (foam + standoff) * z + offset * R_obj_pad[:, 0]
        R_obj_eef = R_obj_pad @ R_eef_pad.T
        t_obj_eef = t_obj_pad - R_obj_eef @ t_eef_pad
        T_obj_eef = jnp.eye(4).at[:3, :3].set(R_obj_eef).at[:3, 3].set(t_obj_eef)
        # clear: the whole hand, open and with the lead finger along its closing path up to s_c
        # (there the lead pad's foam stands ``standoff`` short of the target)
        path = jnp.linspace(0.0, 1.0, n_path) * s_c
        pen = jax.vmap(lambda s: hand_penetration(
            gripper, geom, obj, T_obj_eef, closing_q(gripper, jnp.zeros(3).at[finger].set(s))))(path)
        # and the open hand on its way in, from ``back`` behind the planned pose
        q_open = jnp.asarray(gripper.q_open, jnp.float32)
        behind = back * jnp.arange(n_approach, 0, -1) / n_approach
        pen_in = jax.vmap(lambda d: hand_penetration(
            gripper, geom, obj, T_obj_eef.at[:3, 3].add(-d * z), q_open))(behind)
        return T_obj_eef, z, jnp.maximum(jnp.max(pen), jnp.max(pen_in, initial=0.0))

    T_obj_eef, z_obj, pen = jax.vmap(candidate)(jax.random.split(key, p_world.shape[0]), p_all, f_all)
    clear = pen <= 0.0
    best = jnp.where(clear.any(), jnp.argmax(clear), jnp.argmin(pen))
    T_world_eef = T_world_obj @ T_obj_eef[best]
    axis_world = T_world_obj[:3, :3] @ z_obj[best]
    T_start = T_world_eef.at[:3, 3].add(-back * axis_world)
    axis_eef = T_world_eef[:3, :3].T @ axis_world
    return GraspPlan(T_start, axis_eef, jnp.asarray(back + standoff, jnp.float32), clear.any())


def random_pad_grasp(key: jax.Array, gripper: Gripper, geom: TrueGeometry, obj: jax.Array,
                     T_world_obj: jax.Array, lead_pad: int, n_candidates: int = 256,
                     **kwargs) -> GraspPlan:
    """A random data-collection grasp (§6.1.1-6.1.2): ``lead_pad`` onto a random surface point
    that the hand can reach (the first of ``n_candidates`` random points with a clear
    pre-grasp), facing against its normal.

    256 candidates, not fewer: on a large or hollow object (the pitcher: 40 % of its surface is
    the inside of its wall) few random pre-grasps are clear, and with 32 of them most plans were
    the least-penetrating of none clear, whose first contact is a link or a pad's edge
    (experiments/results/contact_rates.md)."""
    if n_candidates < 1:
        raise ValueError(f"random_pad_grasp: n_candidates must be ≥ 1, got {n_candidates}")
    k_target, k_plan = jax.random.split(key)
    p, n = random_surface_targets(k_target, geom, obj, T_world_obj, n_candidates)
    return plan_pad_grasp(k_plan, gripper, geom, obj, T_world_obj, p, -n, lead_pad, **kwargs)


def cone_pad_grasp(key: jax.Array, gripper: Gripper, geom: TrueGeometry, obj: jax.Array,
                   T_world_obj: jax.Array, cloud, directions: jax.Array,
                   fallback_centre: jax.Array, lead_pad: int, s_obj_max: float = 0.2,
                   n_candidates: int = 32, **kwargs) -> GraspPlan:
    """Coarse exploration (§4.1.3) with the lead pad's normal along the widest unexplored cone.

    The robot computes the cone from its cumulative cloud (an empty cloud gives a random
    direction towards ``fallback_centre``); the straight motion from the bounding sphere towards
    the cone's vertex meets the object where :func:`line_surface_targets` says, and the lead pad
    is brought there (or to the nearest reachable surface sample) facing along the motion.
    """
    k_dir, k_plan = jax.random.split(key)
    axis, vertex = cone_target(k_dir, cloud, directions, fallback_centre)
    p = line_surface_targets(geom, obj, T_world_obj, vertex + 2.0 * s_obj_max * axis, -axis,
                             n_candidates)
    facing = jnp.broadcast_to(-axis, p.shape)
    return plan_pad_grasp(k_plan, gripper, geom, obj, T_world_obj, p, facing, lead_pad, **kwargs)


def steer_until_contact(key: jax.Array, plan_fn, measure_fn, n_tries: int, first_plan=None, first_ok=True):
    """The operator's loop of §6.1.1: plan a grasp, close, look at the tactile image, and retry
    (up to ``n_tries`` times, static) until an active pad reports contact.

    Args:
      key: PRNG key; try i uses ``fold_in(key, i)``, split into plan and measurement keys.
      plan_fn: ``key -> GraspPlan`` (or a (4, 4) palm-first wrist pose).
      measure_fn: ``(key, plan) -> Measurement``.
      first_plan: optionally, the plan of the first try (a grasp chosen beforehand, as next-best
        touch chooses one); the later tries plan with ``plan_fn``. first_ok: () bool, whether
        ``first_plan`` is usable; where it is not, the first try plans with ``plan_fn`` too (no
        second planner in the program for the fallback).

    Returns:
      The first measurement with contact (the last try's when none had any) and the number of
      tries used, ().
    """

    def attempt(i):
        k_plan, k_meas = jax.random.split(jax.random.fold_in(key, i))
        plan = plan_fn(k_plan)
        if first_plan is not None:
            use = (i == 0) & first_ok
            plan = jax.tree.map(lambda a, b: jnp.where(use, a, b), first_plan, plan)
        return measure_fn(k_meas, plan)

    # one copy of the measurement in the program: a while loop from an empty placeholder (tries
    # 0), not a first try followed by a loop (each copy is a full closing and tactile image, and
    # the program's size is what its compile time follows). Most grasps touch at the first try,
    # and the later tries then cost nothing; under vmap the loop runs while any run of the batch
    # still lacks contact.
    shape = jax.eval_shape(attempt, jnp.asarray(0))
    empty = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shape)

    def cond(carry):
        best, tries = carry
        return (tries == 0) | ((tries < n_tries) & ~jnp.any(best.valid))

    def body(carry):
        _, tries = carry
        return attempt(tries), tries + 1

    best, tries = jax.lax.while_loop(cond, body, (empty, jnp.asarray(0)))
    return best, tries
