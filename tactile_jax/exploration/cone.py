"""Widest-unexplored-cone coarse exploration (§4.1.3, Fig. 6), as a pure JAX function.

The cone has its vertex at the centroid of the cumulative contact cloud and contains no contact
point; its axis is the candidate direction (of a fixed Fibonacci set) farthest in angle from
every cloud point. The wrist is placed where the axis meets the bounding sphere of radius
``2 · s_obj_max`` and approaches along the axis towards the centroid, palm first (EEF z = −axis),
until first contact; the fingers then close (Fine Exploration). The roll about the approach axis,
which the paper resolves with Joint Range Availability on the real arm, is drawn at random here;
RRT path planning is out of scope in simulation (the wrist is placed directly).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..objects.scanner import fibonacci_sphere
from ..sensing.fusion import ContactCloud
from .random_grasp import look_at


def cone_directions(n: int = 512) -> jax.Array:
    """(n, 3) candidate cone axes (static)."""
    return jnp.asarray(fibonacci_sphere(n), jnp.float32)


def widest_cone(cloud: ContactCloud, directions: jax.Array, key: jax.Array | None = None, tie=None):
    """Axis (3,), half-angle () and vertex (3,) of the widest point-free cone of the cloud.

    With fewer than one point the half-angle is π and the axis is the first direction.
    ``key`` and ``tie`` (rad, may be traced): the axis is drawn uniformly among the directions
    whose cone is within ``tie`` of the widest, instead of the widest itself (both None: the
    widest). A flat cloud (one face of a box) has two equally wide cones, one on each side, and
    the plain rule takes the same one every time, however often it has led back to that face.
    """
    m = cloud.mask
    w = cloud.count
    vertex = jnp.sum(cloud.points * w[:, None], 0) / jnp.maximum(jnp.sum(w), 1.0)
    v = cloud.points - vertex
    n = jnp.sqrt(jnp.sum(v * v, -1))
    ok = m & (n > 1e-9)
    v = v / jnp.where(ok, n, 1.0)[:, None]
    cos = jnp.where(ok[None, :], directions @ v.T, -1.0)          # (M, C)
    closest = jnp.max(cos, axis=1)
    best = jnp.argmin(closest)
    if key is not None:
        half = jnp.arccos(jnp.clip(closest, -1.0, 1.0))
        near = half >= half[best] - tie
        best = jax.random.categorical(key, jnp.where(near, 0.0, -jnp.inf))
    return directions[best], jnp.arccos(jnp.clip(closest[best], -1.0, 1.0)), vertex


def cone_target(key: jax.Array, cloud: ContactCloud, directions: jax.Array,
                fallback_centre: jax.Array, tie=None) -> tuple[jax.Array, jax.Array]:
    """The next exploration axis (3,) and the point it leaves from (3,): the widest cone's axis
    and vertex, or a random direction (``key``) towards ``fallback_centre`` while the cloud is
    empty. ``tie`` (rad): draw the axis among the cones within ``tie`` of the widest
    (:func:`widest_cone`); None takes the widest."""
    k_tie = None if tie is None else jax.random.fold_in(key, 1)
    axis, _, vertex = widest_cone(cloud, directions, k_tie, tie)
    empty = ~jnp.any(cloud.mask)
    d = jax.random.normal(key, (3,))
    axis = jnp.where(empty, d / jnp.linalg.norm(d), axis)
    return axis, jnp.where(empty, fallback_centre, vertex)


def cone_wrist_pose(key: jax.Array, cloud: ContactCloud, directions: jax.Array,
                    fallback_centre: jax.Array, s_obj_max: float = 0.2) -> jax.Array:
    """Commanded wrist start pose (4, 4) for the next coarse-exploration grasp.

    Args:
      key: PRNG key for the roll (and the first direction when the cloud is empty).
      fallback_centre: (3,) where to aim while the cloud is still empty.
    """
    k_roll, k_dir = jax.random.split(key)
    axis, vertex = cone_target(k_dir, cloud, directions, fallback_centre)
    roll = jax.random.uniform(k_roll, (), minval=0.0, maxval=2 * jnp.pi)
    return look_at(vertex + 2.0 * s_obj_max * axis, vertex, roll)
