"""Voxel-grid filter (as in PCL's VoxelGrid, ref. [40] of the paper).

Points are binned into cubes of side ``res`` anchored at the world origin; each occupied voxel is
replaced by the centroid of its points. Normals, when given, are averaged and renormalised.
This NumPy version is used offline for the database; the estimator's cumulative contact cloud
has a fixed-capacity JAX version in :mod:`tactile_jax.sensing`.
"""

from __future__ import annotations

import numpy as np


def voxel_keys(points: np.ndarray, res: float) -> np.ndarray:
    """(N, 3) int64 voxel index of each point."""
    return np.floor(np.asarray(points, np.float64) / res).astype(np.int64)


_BITS = 21                        # per axis in a packed key: 3 · 21 bits fit one int64


def _packed(keys: np.ndarray, offset: np.ndarray) -> np.ndarray | None:
    """(N,) int64 keys that sort as the rows of ``keys`` (N, 3) sort lexicographically, or None
    where a row minus ``offset`` leaves [0, 2²¹) on some axis. One 1-D sort instead of
    ``np.unique(axis=0)``'s row sort (0.05 s against 1.3 s for 400,000 points)."""
    k = keys - offset
    if len(k) and (k.min() < 0 or k.max() >= 1 << _BITS):
        return None
    return (k[:, 0] << 2 * _BITS) | (k[:, 1] << _BITS) | k[:, 2]


def voxel_filter(points: np.ndarray, res: float, normals: np.ndarray | None = None):
    """Voxel-grid filter.

    Args:
      points: (N, 3).
      res: voxel side in metres.
      normals: optional (N, 3) unit normals, averaged per voxel.
    Returns:
      (M, 3) voxel centroids, sorted by voxel key, and (M, 3) normals if ``normals`` was given.
    """
    points = np.asarray(points, np.float64)
    if len(points) == 0:
        empty = np.zeros((0, 3))
        return (empty, empty.copy()) if normals is not None else empty
    keys = voxel_keys(points, res)
    flat = _packed(keys, keys.min(0))
    # the same groups in the same (lexicographic) order either way; the row sort is the fallback
    _, inv, counts = (np.unique(keys, axis=0, return_inverse=True, return_counts=True) if flat is None
                      else np.unique(flat, return_inverse=True, return_counts=True))
    inv = inv.ravel()
    centroid = np.zeros((len(counts), 3))
    np.add.at(centroid, inv, points)
    centroid /= counts[:, None]
    if normals is None:
        return centroid
    nsum = np.zeros_like(centroid)
    np.add.at(nsum, inv, np.asarray(normals, np.float64))
    norm = np.linalg.norm(nsum, axis=1, keepdims=True)
    # opposite normals in one voxel (thin walls) cancel: keep the first point's normal there.
    first = np.zeros(len(counts), np.int64)
    first[inv[::-1]] = np.arange(len(inv))[::-1]
    nsum = np.where(norm > 1e-6, nsum / np.maximum(norm, 1e-12), normals[first])
    return centroid, nsum


def occupied_voxel_ids(points: np.ndarray, res: float) -> np.ndarray:
    """The occupied voxels as sorted unique int64 ids, one id per voxel key (the scanner's coverage
    count: ids of different calls compare, because every key is packed about the same fixed
    origin). Raises ValueError for a point more than 2²⁰ voxels from the origin (a kilometre at a
    1 mm voxel)."""
    keys = voxel_keys(points, res)
    flat = _packed(keys, np.full(3, -(1 << (_BITS - 1)), np.int64))
    if flat is None:
        raise ValueError(f"a point lies more than 2^20 voxels of {res} m from the origin "
                         f"(|coordinate| up to {np.abs(points).max():.3g} m): is the mesh in metres?")
    return np.unique(flat)
