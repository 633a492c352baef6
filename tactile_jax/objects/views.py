"""Noise-free partial views of database objects, for tests and acceptance checks of the estimators."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry.voxel import voxel_filter


def partial_view(db, o: int, rng: np.random.Generator, keep_above: float, M: int):
    """The fine-cloud points of object ``o`` beyond the ``keep_above`` quantile along a random
    direction, voxel-filtered at 3 mm (a contact cloud's resolution), at most M of them, at a
    random pose.

    Returns the cloud padded to (M, 3) float32 in the world, its mask (M,), the true pose (4, 4),
    the object's fine points and the view direction (object frame).
    """
    fine, fmask = np.asarray(db.fine_points), np.asarray(db.fine_mask)
    P = fine[o][fmask[o]]
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    s = (P - P.mean(0)) @ d
    part = voxel_filter(P[s > np.quantile(s, keep_above)], 0.003)
    part = part[rng.permutation(len(part))[:M]]
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.normal(size=3) * 0.05
    c = np.zeros((M, 3), np.float32)
    c[:len(part)] = part @ T[:3, :3].T + T[:3, 3]
    return c, np.arange(M) < len(part), T, P, d
