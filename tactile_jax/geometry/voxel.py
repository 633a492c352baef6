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
    _, inv, counts = np.unique(voxel_keys(points, res), axis=0, return_inverse=True,
                               return_counts=True)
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


def occupied_voxels(points: np.ndarray, res: float) -> set[tuple[int, int, int]]:
    """The set of occupied voxel keys (used for scan coverage)."""
    return set(map(tuple, voxel_keys(points, res)))
