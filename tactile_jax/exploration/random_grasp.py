"""Random data-collection grasps (§6.1.1-6.1.2).

The wrist starts at a random point on a sphere of radius ``2 · s_obj_max`` around the object and
looks at a random point near the object's centre, with a random roll; it then approaches along
its z axis until first contact (:func:`tactile_jax.sensing.contact.approach`) and closes the
fingers. Motion planning of the arm (RRT, redundancy resolution) is out of scope in simulation:
the wrist is placed directly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def look_at(position: jax.Array, target: jax.Array, roll: jax.Array) -> jax.Array:
    """(4, 4) pose at ``position`` whose z axis points at ``target``, rolled by ``roll`` rad."""
    z = target - position
    z = z / jnp.maximum(jnp.linalg.norm(z), 1e-12)
    helper = jnp.where(jnp.abs(z[0]) < 0.9, jnp.array([1.0, 0, 0]), jnp.array([0, 1.0, 0]))
    x = jnp.cross(helper, z)
    x = x / jnp.linalg.norm(x)
    y = jnp.cross(z, x)
    c, s = jnp.cos(roll), jnp.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    return jnp.eye(4).at[:3, 0].set(x).at[:3, 1].set(y).at[:3, 2].set(z).at[:3, 3].set(position)


def random_wrist_pose(key: jax.Array, centre: jax.Array, s_obj_max: float = 0.2,
                      aim_sigma: float = 0.02) -> jax.Array:
    """A random start pose of the wrist for one grasp, (4, 4) world frame.

    Args:
      key: PRNG key (split into direction, aim and roll sub-keys).
      centre: (3,) a point near the object (its pose's origin, or the cloud centroid).
      aim_sigma: σ (m) of the aim point around ``centre``.
    """
    k_dir, k_aim, k_roll = jax.random.split(key, 3)
    d = jax.random.normal(k_dir, (3,))
    d = d / jnp.maximum(jnp.linalg.norm(d), 1e-12)
    aim = centre + aim_sigma * jax.random.normal(k_aim, (3,))
    roll = jax.random.uniform(k_roll, (), minval=0.0, maxval=2 * jnp.pi)
    return look_at(centre + 2.0 * s_obj_max * d, aim, roll)
