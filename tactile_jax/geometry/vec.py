"""3-vector arithmetic written coordinate by coordinate.

XLA's CPU backend does not vectorise a reduction over a trailing axis of 3: ``jnp.sum(a * b, -1)``
on (F, 3) arrays, ``jnp.cross`` followed by such a sum, or ``jnp.sum((a[:, None] - b[None]) ** 2,
-1)`` run as scalar loops. Written as sums of per-coordinate products over (F,) columns they
vectorise. Measured on two CPU cores (``experiments/results/compile.md``, 2026-12-18): a
Möller–Trumbore cast of 4 × 432 rays against 5,120 triangles 638 → 69 ms (1,157 → 195 ms at LLVM
level 0), pairwise distances of 1,024 × 4,096 points 183 → 10.5 ms. The values agree with the
trailing-axis forms up to float rounding (the order of the three terms).

Vectors here are tuples ``(x, y, z)`` of arrays of one shape; :func:`xyz` splits an (..., 3)
array into one.
"""

from __future__ import annotations

import jax


def xyz(a: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The three coordinate columns of an (..., 3) array."""
    return a[..., 0], a[..., 1], a[..., 2]


def dot(a, b) -> jax.Array:
    """a · b of two coordinate tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b) -> tuple[jax.Array, jax.Array, jax.Array]:
    """a × b of two coordinate tuples."""
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def in_frame(a, R) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The coordinates of the tuple a in the frame whose axes are the columns of R: a · R[:, k]
    for k = 0, 1, 2. R is (3, 3, ...); its trailing axes broadcast against a's arrays."""
    return tuple(a[0] * R[0, k] + a[1] * R[1, k] + a[2] * R[2, k] for k in range(3))


def sq_distances(a: jax.Array, b: jax.Array) -> jax.Array:
    """(M, N) squared distances between the points a (M, 3) and b (N, 3)."""
    A, B = a.T, b.T
    return (A[0][:, None] - B[0]) ** 2 + (A[1][:, None] - B[1]) ** 2 + (A[2][:, None] - B[2]) ** 2
