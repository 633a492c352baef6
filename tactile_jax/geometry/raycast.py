"""Ray casting against triangle meshes in JAX (Möller–Trumbore, brute force over triangles).

Used by the simulated laser scanner of the database build (§4.2) and, later, by the tactile
sensels, which cast a ray along each sensel normal against the object's true geometry. Triangles
are passed as a fixed-capacity padded buffer with a validity mask, so one compiled program serves
meshes of any size up to the capacity.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .vec import cross, dot, xyz

_EPS_DET = 1e-12
_EPS_T = 1e-7
_NO_HIT = 3.0e38


class Triangles(NamedTuple):
    """Padded triangle buffer.

    v0, e1, e2: (F, 3) first vertex and the two edge vectors v1 - v0, v2 - v0.
    normal: (F, 3) unit face normals (outward for a consistently wound watertight mesh).
    mask: (F,) bool, False for padding.
    """

    v0: jax.Array
    e1: jax.Array
    e2: jax.Array
    normal: jax.Array
    mask: jax.Array


def triangles_from_mesh(vertices: np.ndarray, faces: np.ndarray, capacity: int | None = None,
                        bucket: int = 512) -> Triangles:
    """Pack a mesh into a :class:`Triangles` buffer.

    The capacity defaults to the face count rounded up to a multiple of ``bucket``, so that
    meshes of similar size share one compiled kernel.
    """
    tri = np.asarray(vertices, np.float64)[np.asarray(faces)]
    n = len(tri)
    cap = capacity if capacity is not None else max(bucket, -(-n // bucket) * bucket)
    if n > cap:
        raise ValueError(f"mesh has {n} faces, more than the triangle capacity {cap}")
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    nrm = np.cross(e1, e2)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
    pad = lambda a: np.concatenate([a, np.zeros((cap - n, 3))]).astype(np.float32)
    mask = np.arange(cap) < n
    return Triangles(*(jnp.asarray(pad(a)) for a in (tri[:, 0], e1, e2, nrm)), jnp.asarray(mask))


def ray_cast(tris: Triangles, origin: jax.Array, direction: jax.Array) -> tuple[jax.Array, jax.Array]:
    """First hit of one ray.

    Args:
      origin, direction: (3,) ray start and (not necessarily unit) direction.
    Returns:
      t: () distance along ``direction`` in units of its length; ``inf`` if no hit.
      face: () int32 index of the hit face; -1 if no hit.
    """
    # Möller–Trumbore barycentrics; the distance comes from the plane equation with the unit
    # face normal, which is better conditioned in float32 for small, far triangles. Written per
    # coordinate (geometry.vec): 9× faster on the CPU than sums over the trailing axis.
    e1, e2, nrm, d = xyz(tris.e1), xyz(tris.e2), xyz(tris.normal), xyz(direction)
    pvec = cross(d, e2)                                       # (F,) × 3
    det = dot(e1, pvec)                                       # (F,)
    denom = dot(nrm, d)
    ok = (jnp.abs(det) > _EPS_DET) & (jnp.abs(denom) > 1e-9)
    inv = 1.0 / jnp.where(ok, det, 1.0)                       # double-where: no inf/NaN
    tvec = xyz(origin - tris.v0)
    u = dot(tvec, pvec) * inv
    qvec = cross(tvec, e1)
    v = dot(d, qvec) * inv
    t = -dot(nrm, tvec) / jnp.where(ok, denom, 1.0)
    hit = ok & tris.mask & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > _EPS_T)
    # a finite sentinel for the search: comparisons against inf are not reliable in every
    # compiled (batched) form on the CPU backend.
    t = jnp.where(hit, t, _NO_HIT)
    face = jnp.argmin(t)
    t_min = jnp.min(t)
    found = jnp.any(hit)
    return jnp.where(found, t_min, jnp.inf), jnp.where(found, face, -1).astype(jnp.int32)


@jax.jit
def ray_cast_many(tris: Triangles, origins: jax.Array, directions: jax.Array):
    """:func:`ray_cast` for (R, 3) rays; processed in blocks to bound memory."""
    f = lambda od: ray_cast(tris, od[0], od[1])
    return jax.lax.map(f, (origins, directions), batch_size=256)
